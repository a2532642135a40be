"""``python -m bevlab.data.check dataset=nuscenes|kitti360``: every file the job reads on
the real layouts (the fixtures), each missing group at once with the command that makes
it; a complete fixture has no problem."""

import shutil

import pytest

from bevlab.data import check
from bevlab.jobs import build_job
from tests.fixtures.kitti360 import write_kitti360
from tests.fixtures.nuscenes import write_nuscenes
from tests.helpers import smoke_config


@pytest.fixture(scope="module")
def roots(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("check")
    return {"nuscenes": write_nuscenes(tmp / "nuscenes"), "kitti360": write_kitti360(tmp / "kitti")}


def check_job_data(tmp_path, dataset, root, *overrides):
    """(samples, problems) of the job's data on ``dataset`` at ``root``."""
    extra = ["dataset.version=v1.0-mini"] if dataset == "nuscenes" else []
    cfg = smoke_config(tmp_path, [f"dataset={dataset}", f"dataset.root={root}", *extra,
                                  "dataset.image_size=[64,32]", *overrides])  # fmt: skip
    return check.check_job_data(build_job(cfg, network=False).datamodule)


@pytest.mark.parametrize("dataset", ["nuscenes", "kitti360"])
def test_complete_fixture_has_no_problem(tmp_path, roots, dataset):
    for mode in ("rendbev", "supervised"):
        n, problems = check_job_data(tmp_path, dataset, roots[dataset], f"mode={mode}")
        assert n > 0 and problems == [], (mode, problems)


def test_nuscenes_lists_every_missing_group_with_its_command(tmp_path, roots):
    root = tmp_path / "n"
    shutil.copytree(roots["nuscenes"], root)
    (root / "bevlab" / "pon_labels" / "sd_cam_0_3.png").unlink()
    shutil.rmtree(root / "bevlab" / "pv")
    (root / "bevlab" / "depth" / "metric3d_giant2" / "sd_cam_0_6.png").unlink()
    next((root / "samples" / "CAM_FRONT").glob("*.jpg")).unlink()
    n, problems = check_job_data(tmp_path, "nuscenes", root)
    text = "\n".join(problems)
    assert "train: depth in" in text and "prepare depth --root" in text  # rendbev's targets
    assert "train: " in text and "no precomputed pv for RendBEV" in text
    assert "val: PON BEV labels" in text or "train: PON BEV labels" not in text
    assert "images in " in text and "download nuScenes' samples/" in text
    n, problems = check_job_data(tmp_path, "nuscenes", root, "mode=supervised")
    assert any("PON BEV labels" in p and "prepare nuscenes_labels" in p for p in problems)


def test_kitti360_names_missing_labels_and_depth(tmp_path, roots):
    root = tmp_path / "k"
    shutil.copytree(roots["kitti360"], root)
    masks = sorted((root / "KITTI-360-BEV" / "bev_msk" / "bev_ortho").glob("*.png"))
    masks[0].unlink()
    shutil.rmtree(root / "bevlab" / "depth")
    text = "\n".join(check_job_data(tmp_path, "kitti360", root)[1])
    assert "no precomputed depth for RendBEV" in text and "prepare depth --dataset kitti360" in text
    text = "\n".join(check_job_data(tmp_path, "kitti360", root, "mode=supervised")[1])
    assert "SkyEye's BEV labels" in text and "download KITTI-360-BEV" in text


def test_a_missing_root_is_one_problem(tmp_path):
    n, problems = check_job_data(tmp_path, "nuscenes", tmp_path / "none")
    assert n == 0 and len(problems) == 1 and "nuScenes not found at" in problems[0]
