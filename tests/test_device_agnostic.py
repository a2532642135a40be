"""Device-agnostic code, checked on the CPU: the supervised training step and its metric
run with every tensor on PyTorch's ``meta`` device, where an op that mixes in a tensor
made on the CPU (a factory without ``device=``), a ``.numpy()`` or a host synchronisation
(``.item()``, ``if tensor.any()``) fails, as it would fail or stall on a GPU. The
rendering step packs the valid target pixels (``nonzero``: a data-dependent size the meta
device cannot compute); it runs on a GPU in ``make test-gpu`` (``tests/gpu``)."""

import pytest
import torch

from bevlab.jobs import build_job
from bevlab.metrics import MaskedIoU
from tests.helpers import smoke_cache, smoke_config


def _on(batch: dict, device: str) -> dict:
    return {k: v.to(device) if torch.is_tensor(v) else v for k, v in batch.items()}


@pytest.mark.parametrize(
    "overrides",
    [[], ["dataset=synthetic_kitti360"], ["model=skyeye"], ["model=lss"]],
    ids=["simple_bev-multilabel", "simple_bev-multiclass", "skyeye", "lss"],
)
def test_supervised_step_and_metric_keep_to_the_batchs_device(tmp_path, overrides):
    cfg = smoke_config(tmp_path, overrides, cache=smoke_cache())
    job = build_job(cfg, "supervised")
    dm = job.datamodule
    dm.prepare_data()
    dm.setup("validate")
    batch = _on(next(iter(dm.split_dataloader("val"))), "meta")
    task = job.bev_task.to("meta")
    terms = task._losses(batch)
    task.total_loss(terms).backward()
    assert all(v.device.type == "meta" for v in terms.values())
    assert all(p.grad is not None and p.grad.device.type == "meta" for p in task.parameters())
    iou = MaskedIoU(job.space.num_classes, job.space.multilabel).to("meta")
    iou.update(task(batch), batch["bev_target"], batch["bev_valid"])
    assert iou.tp.device.type == "meta"


def test_a_cpu_tensor_in_a_meta_step_fails():
    """The check can fail: the fault class it stands for raises on the meta device."""
    with pytest.raises(RuntimeError, match="meta"):
        torch.ones(3, device="meta") * torch.arange(3)
    with pytest.raises((RuntimeError, NotImplementedError)):
        torch.ones(3, device="meta").any().item()
