"""The KITTI-360 adapter on a tiny fixture in the native layout (KITTI-360, SkyEye's
KITTI-360-BEV, S4C's pseudolabels)."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from bevlab.data.frames import TargetConfig
from bevlab.data.kitti360 import Kitti360DataModule, Kitti360Sequences
from bevlab.data.kitti360_index import Kitti360Index, read_cam0_to_world, read_perspective
from bevlab.geometry import BEVGrid
from bevlab.world.schemes import SKYEYE_CLASSES
from tests.fixtures.kitti360 import (
    CAR_COLS,
    CAR_ROWS,
    CX,
    CY,
    DEPTH_M,
    FX,
    LABELLED,
    H,
    W,
    write_kitti360,
)

ROOT = Path(__file__).resolve().parents[1]
R = 25.0 / 336.0
FULL = BEVGrid(x=(0.0, 704 * R), y=(384 * R, -384 * R), resolution=R)
COARSE = BEVGrid(x=(0.0, 704 * R), y=(384 * R, -384 * R), resolution=8 * R)  # 88 x 96 cells
TO_BEV = {"road": "road", "car": "car", "rider": "two_wheeler"}


@pytest.fixture(scope="module")
def kitti_root(tmp_path_factory):
    return write_kitti360(tmp_path_factory.mktemp("kitti360"))


def _ds(root, split="train", **kw):
    kw.setdefault("pv_to_bev", TO_BEV)
    return Kitti360Sequences(
        Kitti360Index(root, root / "KITTI-360-BEV"), split, kw.pop("grid", FULL), **kw
    )


def test_perspective_gives_K_and_size(kitti_root):
    K, size = read_perspective(kitti_root / "calibration" / "perspective.txt")
    assert size == (W, H)
    assert torch.allclose(K, torch.tensor([[FX, 0, CX], [0, FX, CY], [0, 0, 1]]), atol=1e-4)


def test_the_official_tools_read_the_fixture(kitti_root):
    import numpy as np

    project = pytest.importorskip(
        "kitti360scripts.helpers.project", reason="kitti360scripts missing"
    )
    umsgpack = pytest.importorskip("umsgpack", reason="u-msgpack-python missing")
    seq = "2013_05_28_drive_0000_sync"
    cam = project.CameraPerspective(str(kitti_root), seq=seq, cam_id=0)
    K, size = read_perspective(kitti_root / "calibration" / "perspective.txt")
    assert np.allclose(cam.K[:, :3], K.numpy(), atol=1e-5) and (cam.width, cam.height) == size
    ours = read_cam0_to_world(kitti_root / "data_poses" / seq / "cam0_to_world.txt")
    assert sorted(ours) == sorted(int(f) for f in cam.frames)
    for f, T in ours.items():  # the devkit's pose @ cam_to_pose @ inv(R_rect) = cam0_to_world
        assert np.allclose(cam.cam2world[float(f)], T.numpy(), atol=1e-6), f
    with open(kitti_root / "KITTI-360-BEV" / "metadata_ortho.bin", "rb") as fid:
        meta = umsgpack.unpack(fid, encoding="utf-8")  # as SkyEye's dataset reads it
    ids = {d["id"]: d["cat"] for d in meta["images"]}
    assert ids == Kitti360Index(kitti_root, kitti_root / "KITTI-360-BEV").cat


def test_frames_without_pose_are_counted_and_left_out(kitti_root, caplog):
    ds = _ds(kitti_root, with_targets=False)
    assert len(ds) == 7 and "1 of 8 samples have no pose" in caplog.text
    assert [ds.sample_id(r)[-2:] for r in ds.index[2:4]] == ["02", "04"]  # frame 3 skipped


def test_sample_image_K_poses_depth_and_pv(kitti_root):
    ds = _ds(kitti_root, size=(44, 16), targets=TargetConfig(offsets=(-1, 0, 1, 2)))
    s = ds[2]  # frame 2; its neighbours in pose order: 1, 2, 4, 5 (frame 3 has no pose)
    assert s["image"].shape == (3, 16, 44)
    assert torch.allclose(s["K"][0, 0], torch.tensor(FX * 44 / W))
    assert torch.allclose(s["K"][1, 2], torch.tensor((CY + 0.5) * 16 / H - 0.5))
    # poses 1000 m from the world origin: relative poses along the optical axis stay exact
    assert torch.allclose(s["T_ref_tgt"][:, 2, 3], torch.tensor([-1.0, 0.0, 2.0, 3.0]), atol=1e-6)
    assert torch.allclose(s["tgt_dt"], torch.tensor([-0.1, 0.0, 0.2, 0.3]))
    assert torch.allclose(s["tgt_depth"], torch.tensor(DEPTH_M))
    sem, ok = s["tgt_semantics"], s["tgt_valid"]
    assert sem.shape == (4, 16, 44)
    assert not ok[:, :8].any() and ok[:, 8:].all()  # sky (upper half) ignored
    assert sem[0, 12, 5] == SKYEYE_CLASSES.index("road") and sem[0, 12, 40] == SKYEYE_CLASSES.index(
        "car"
    )
    assert torch.allclose(s["T_bev_cam"][2, 3], torch.tensor(1.55))


def test_voxel_band_follows_the_ground_of_the_pitched_camera(kitti_root):
    """cam0 looks 5.6416 degrees down (SkyEye's fv_extrinsics): the ground 5..52 m ahead
    must land at BEV z = 0 and x = its level distance, inside grid.z = [-1, 3] at every
    range (a camera-aligned band lay under the ground beyond about 30 m)."""
    import math

    T = _ds(kitti_root, size=(W, H))[0]["T_bev_cam"].double()
    pitch, height = math.radians(5.6416), 1.55
    d = torch.linspace(5.0, 52.4, 20, dtype=torch.float64)
    y_cam = height * math.cos(pitch) - d * math.sin(pitch)  # the ground, camera frame
    z_cam = height * math.sin(pitch) + d * math.cos(pitch)
    ground = torch.stack([torch.zeros_like(d), y_cam, z_cam, torch.ones_like(d)])
    bev = T @ ground
    assert bev[2].abs().max() < 1e-5 and (bev[0] - d).abs().max() < 1e-5


def test_pv_ground_truth_reads_kitti360_semantics(kitti_root):
    targets = TargetConfig(offsets=(0,), pv_source="gt")
    s = _ds(kitti_root, targets=targets, pv_to_bev={"road": "road"}, size=(W, H))[0]
    sem, ok = s["tgt_semantics"][0], s["tgt_valid"][0]
    assert not ok[: H // 3].any() and ok[H // 3 :].all()  # sky ignored
    road, building = SKYEYE_CLASSES.index("road"), SKYEYE_CLASSES.index("building")
    assert (sem[H // 3 :, : W // 2] == road).all() and (sem[H // 3 :, W // 2 :] == building).all()


def test_bev_mask_is_transposed_to_bevlab_grid(kitti_root):
    ds = _ds(kitti_root, with_targets=False)
    s = ds[0]
    ids, valid = s["bev_target"], s["bev_valid"]
    assert ids.shape == (704, 768)
    # the car segment: mask rows 300..319 (lateral, 84..65 cells left of the centre),
    # columns 200..239 (forward from the camera)
    car = SKYEYE_CLASSES.index("car")
    assert (ids[CAR_COLS, CAR_ROWS] == car).all() and (ids == car).sum() == 20 * 40
    x, y = 220.5 * R, (384 - 310.5) * R  # metres forward and left of the car's centre cell
    (r, c), _ = FULL.metric_to_cell(torch.tensor([x, y]))
    assert ids[r, c] == car
    assert (ids[100:400, :] != 255).all() and not valid[:100].any() and not valid[400:].any()
    coarse = _ds(kitti_root, with_targets=False, grid=COARSE)[0]["bev_target"]
    assert coarse.shape == (88, 96) and coarse[27, 38] == car  # mask column 27*8+4, row 38*8+4


def test_label_fraction_reads_skyeye_files(kitti_root):
    dm = Kitti360DataModule(
        str(kitti_root), None, list(SKYEYE_CLASSES), grid=FULL, size=(44, 16), pv_to_bev=TO_BEV,
        fraction_rule="skyeye", mode="supervised", label_fraction=0.10, batch_size=2, num_workers=0,
    )  # fmt: skip
    dm.setup("fit")
    assert len(dm.train_set) == LABELLED[10] and len(dm.val_set) == 4
    batch = next(iter(dm.val_dataloader()))
    assert batch["bev_target"].shape == (2, 704, 768) and "tgt_semantics" in batch
    dm.fraction = 0.2
    with pytest.raises(FileNotFoundError, match=r"train_20.txt: missing.*label_fraction=0.2"):
        dm.setup("fit")


def test_missing_parts_are_named(kitti_root, tmp_path):
    with pytest.raises(
        FileNotFoundError,
        match=r"KITTI-360 not found at .*missing \[.*perspective.txt.*dataset=synthetic_kitti360",
    ):
        Kitti360Index(tmp_path, tmp_path / "KITTI-360-BEV")
    root = tmp_path / "k"
    shutil.copytree(kitti_root, root)
    shutil.rmtree(root / "bevlab" / "depth")
    with pytest.raises(
        FileNotFoundError, match=r"no precomputed depth.*prepare depth --dataset kitti360"
    ):
        _ds(root)
    shutil.copytree(kitti_root / "bevlab" / "depth", root / "bevlab" / "depth")
    shutil.rmtree(root / "bevlab" / "pv")
    with pytest.raises(
        FileNotFoundError, match=r"no PV labels.*S4C's pseudolabels.*dataset.pv_root"
    ):
        _ds(root)
    shutil.copytree(kitti_root / "bevlab" / "pv", root / "bevlab" / "pv")
    (
        root
        / "bevlab"
        / "depth"
        / "metric3d_giant2"
        / "2013_05_28_drive_0000_sync"
        / "0000000005.png"
    ).unlink()
    with pytest.raises(
        FileNotFoundError,
        match=r"depth in .*: 1 of 7 files missing .*0000000005.png.*prepare depth --dataset kitti360",
    ):
        _ds(root)
    (
        root
        / "KITTI-360-BEV"
        / "bev_msk"
        / "bev_ortho"
        / "2013_05_28_drive_0002_sync;0000000001.png"
    ).unlink()
    with pytest.raises(
        FileNotFoundError, match=r"SkyEye's BEV labels in .*: 1 of 4 files missing .*0000000001.png"
    ):
        _ds(root, "val", with_targets=False)
    with pytest.raises(ValueError, match=r"dataset.pv_to_bev: PV classes \['cat'\] are not among"):
        _ds(kitti_root, pv_to_bev={"cat": "car"})
    with pytest.raises(
        ValueError, match=r"dataset.pv_to_bev: 'road' maps to 'lane', not a BEV class"
    ):
        _ds(kitti_root, pv_to_bev={"road": "lane"})


@pytest.mark.slow  # every KITTI-360 recipe runs so in tests/test_real_experiments.py (slow)
def test_recipe_runs_end_to_end_on_the_fixture(kitti_root, tmp_path):
    cmd = [
        sys.executable,
        str(ROOT / "src" / "train.py"),
        "+experiment=kitti360_1pct",
        "profile=smoke",
        f"dataset.root={kitti_root}",
        "dataset.image_size=[64,32]",
        f"dataset.grid.resolution={8 * R}",
        "ablation/offsets=t-1_t+1",
        f"paths.output_dir={tmp_path}/out",
    ]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "finetune" in r.stdout and "val IoU (kitti360" in r.stdout
