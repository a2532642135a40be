"""The thesis' sizes on the CPU (slow): every model trains 2 RendBEV steps and evaluates 2
val batches at ``profile=full`` on the real-dataset fixtures, nuScenes (896 x 448 px into
PON's 196 x 200 grid) and KITTI-360 (1408 x 384 px into SkyEye's 704 x 768 grid), each in
its own process, so that a shape or memory error shows here and not on a rented GPU.
Batch size 1 (the figures scale with it); the peak resident memory of each run is
printed (``pytest -s``) and must leave the machine room. On a 2-core AVX2 CPU the
KITTI-360 Simple-BEV case takes more than 25 minutes (oneDNN's reference kernel for one
convolution's weight gradient at 704 x 768); the others take under 2 minutes each."""

import json
import os

import pytest
from omegaconf import OmegaConf

from tests.fixtures.kitti360 import write_kitti360
from tests.fixtures.nuscenes import write_nuscenes
from tests.helpers import run_script

MODELS = ["simple_bev", "skyeye", "lss"]


@pytest.fixture(scope="module")
def roots(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("full")
    return {
        "nuscenes": [
            f"dataset.root={write_nuscenes(tmp / 'nuscenes')}",
            "dataset.version=v1.0-mini",
        ],
        "kitti360": [f"dataset.root={write_kitti360(tmp / 'kitti360')}"],
    }


def _available_mib() -> float:
    with open("/proc/meminfo") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("MemTotal:")) / 1024


@pytest.mark.slow
@pytest.mark.timeout(3600)
@pytest.mark.parametrize("dataset", ["nuscenes", "kitti360"])
@pytest.mark.parametrize("model", MODELS)
def test_every_model_trains_and_evaluates_at_the_thesis_sizes(tmp_path, roots, dataset, model):
    out = tmp_path / "out"
    r = run_script(
        "train.py", "profile=full", f"dataset={dataset}", *roots[dataset], f"model={model}",
        "trainer.max_steps=2", "trainer.ckpt_every=2", "trainer.curve_every=0",
        "trainer.vis_every=0", "trainer.progress_bar=false", "data.batch_size=1",
        "data.num_workers=0", "data.max_val_samples=2", f"paths.output_dir={out}",
        f"paths.cache_dir={tmp_path / 'cache'}", timeout=3000,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    (path,) = out.rglob("metrics.json")
    m = json.loads(path.read_text())
    assert m["step"] == 2 and 0.0 <= m["val/mIoU"] <= 1.0
    cfg = OmegaConf.load(path.parent / "config.yaml")
    assert list(cfg.dataset.image_size) == ([896, 448] if dataset == "nuscenes" else [1408, 384])
    print(
        f"\nfull size {dataset} {model}: peak RSS {m['peak_rss_mib']:.0f} MiB, "
        f"{m['wall_time_s']:.0f} s (2 steps, 2 val batches, batch 1, "
        f"{os.cpu_count()} CPUs)"
    )
    assert m["peak_rss_mib"] < 0.9 * _available_mib()
