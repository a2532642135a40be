"""Every recipe on the real dataset it names, read from tiny fixtures in the native formats
(nuScenes, KITTI-360) and from the world's VS-Sim export: each runs end to end on the
smoke profile (slow: ``make test-all``; ``make test`` trains the density field on the
nuScenes fixture and reads both fixtures)."""

import shutil
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from bevlab.jobs import train
from bevlab.world.export_vssim import export
from tests.fixtures.kitti360 import write_kitti360
from tests.fixtures.nuscenes import write_nuscenes
from tests.helpers import smoke_cache, smoke_config

CONF = str(Path(__file__).resolve().parents[1] / "src" / "bevlab" / "conf")
R = 25 / 336  # SkyEye's mask cells; the fixture runs on 8 x coarser cells
VSSIM_VIEWS = [f"vssim_{v}" for v in ("default", "bottom", "top_left", "roll_p5", "pitch_m10",
                                      "pitch_m5", "pitch_p5", "pitch_p10")]  # fmt: skip


def _kind(name: str) -> str:
    with initialize_config_dir(version_base="1.3", config_dir=CONF):
        return compose("train", overrides=[f"+experiment={name}"]).dataset.kind


REAL = [
    (p.stem, kind)
    for p in sorted((Path(CONF) / "experiment").glob("*.yaml"))
    if (kind := _kind(p.stem)) != "synthetic"
]


@pytest.fixture(scope="module")
def roots(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("real")
    nusc = write_nuscenes(tmp / "nuscenes")
    kitti = write_kitti360(tmp / "kitti360")
    for root in (nusc, kitti):  # the depth ablation's Small model reads its own folder
        depth = root / "bevlab" / "depth"
        shutil.copytree(depth / "metric3d_giant2", depth / "metric3d_small")
    cfg = smoke_config(tmp, ["dataset=synthetic_vssim"], cache=smoke_cache())
    world = OmegaConf.to_container(cfg.dataset.world, resolve=True)
    export(world, smoke_cache(), tmp / "vssim", VSSIM_VIEWS, workers=1)
    return {
        "nuscenes": [
            f"dataset.root={nusc}",
            "dataset.version=v1.0-mini",
            "dataset.image_size=[64,32]",
        ],
        "kitti360": [
            f"dataset.root={kitti}",
            "dataset.image_size=[64,32]",
            f"dataset.grid.resolution={8 * R}",
        ],
        "vssim": [f"dataset.root={tmp / 'vssim'}"],
    }


@pytest.mark.slow
@pytest.mark.parametrize("name,kind", REAL, ids=[n for n, _ in REAL])
def test_every_real_recipe_runs_on_its_fixture(name, kind, roots, tmp_path):
    cfg = smoke_config(tmp_path, [f"+experiment={name}", *roots[kind]])
    if name == "vssim_random":  # random rigs exist only in the world
        with pytest.raises(ValueError, match="random rigs exist only in the synthetic world"):
            train(cfg, tmp_path)
        return
    m = train(cfg, tmp_path)
    assert m["step"] >= 4
    assert any(k.startswith(("val/mIoU", "val/depth/")) for k in m), sorted(m)[:10]
