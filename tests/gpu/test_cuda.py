"""On a CUDA device (``make test-gpu``; skipped where there is none): the training step of
every renderer and motion strategy, the supervised step of every model, evaluation on the
device, a smoke training with the visualiser, the benchmark's step figures."""

import json
import subprocess
import sys

import pytest
import torch

from bevlab.jobs import build_job, evaluate, train
from tests.helpers import smoke_cache, smoke_config

pytestmark = [
    pytest.mark.gpu,
    pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device"),
]
GPU = ["trainer.accelerator=gpu", "trainer.devices=1"]


def _step(tmp_path, mode, overrides):
    job = build_job(smoke_config(tmp_path, [*GPU, *overrides], cache=smoke_cache()), mode)
    dm = job.datamodule
    dm.prepare_data()
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    batch = {k: v.cuda() if torch.is_tensor(v) else v for k, v in batch.items()}
    task = job.bev_task.cuda()
    terms = task._losses(batch)
    task.total_loss(terms).backward()
    return terms, task


@pytest.mark.parametrize(
    "overrides",
    [[], ["renderer=volumetric_step"], ["renderer=volumetric_world"], ["+motion=mask"],
     ["+motion=flow"], ["dataset=synthetic_kitti360"]],
    ids=["depth", "volumetric_step", "volumetric_world", "motion_mask", "motion_flow",
         "kitti360"],
)  # fmt: skip
def test_rendering_step_on_the_gpu(tmp_path, overrides):
    terms, task = _step(tmp_path, "rendbev", overrides)
    assert all(v.is_cuda and torch.isfinite(v) for v in terms.values())
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in task.parameters())


@pytest.mark.parametrize("model", ["simple_bev", "skyeye", "lss"])
def test_supervised_step_of_every_model_on_the_gpu(tmp_path, model):
    terms, _ = _step(tmp_path, "supervised", [f"model={model}"])
    assert all(v.is_cuda and torch.isfinite(v) for v in terms.values())


def test_evaluation_runs_the_model_on_the_gpu(tmp_path):
    job = build_job(smoke_config(tmp_path, GPU, cache=smoke_cache()))
    job.datamodule.prepare_data()
    job.datamodule.setup("validate")
    devices = []
    hook = job.bev_task.model.register_forward_hook(lambda m, i, o: devices.append(o.device.type))
    res = evaluate(job, "val")
    hook.remove()
    assert devices and set(devices) == {"cuda"}
    assert {"model", "IPM", "depth_unprojection"} <= set(res)


def test_smoke_training_with_visualisation_on_the_gpu(tmp_path):
    cfg = smoke_config(tmp_path, [*GPU, "trainer.precision=16-mixed", "trainer.vis_every=2"])
    m = train(cfg, tmp_path)
    assert m["step"] == cfg.trainer.max_steps and 0.0 <= m["val/mIoU"] <= 1.0
    assert m["peak_gpu_mib"] > 0 and list((tmp_path / "vis").glob("step_*.png"))


def test_benchmark_step_figures_on_the_gpu():
    out = subprocess.run(
        [sys.executable, "-m", "bevlab.bench", "--device", "cuda", "--step-only"],
        capture_output=True, text=True, timeout=600, check=True,
    )  # fmt: skip
    figures = json.loads(out.stdout.strip().splitlines()[-1])
    assert figures["step_s"] > 0 and figures["render_loss_s"] > 0, figures
