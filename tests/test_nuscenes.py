"""The nuScenes adapter on a tiny fixture in the native layout."""

import subprocess
import sys
from pathlib import Path

import pytest
import torch

from bevlab.data.frames import TargetConfig
from bevlab.data.nuscenes import NuScenesDataModule, NuScenesIndex, NuScenesSequences, pon_scenes
from bevlab.data.splits import label_fraction
from tests.fixtures.nuscenes import FX, KEYFRAMES, SWEEPS, H, W, write_nuscenes

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def nusc_root(tmp_path_factory):
    return write_nuscenes(tmp_path_factory.mktemp("nuscenes"))


def test_pon_split_files():
    train, val = pon_scenes("train"), pon_scenes("val")
    assert len(train) == 698 and len(val) == 148 and not set(train) & set(val)
    assert {"scene-0757", "scene-0796"} <= set(val) and "scene-0061" in train


def test_index_orders_the_chain_and_composes_poses(nusc_root):
    idx = NuScenesIndex(nusc_root, "v1.0-mini")
    frames = idx.scenes["scene-0061"]
    assert len(frames) == KEYFRAMES + (KEYFRAMES - 1) * SWEEPS
    assert [f.key for f in frames[:4]] == [True, False, False, True]
    T = frames[1].T_world_cam
    # camera 1.7 m ahead and 1.5 m above the ego, ego at x = 1; the optical axis is global +x
    assert torch.allclose(T[:3, 3], torch.tensor([2.7, 0.0, 1.5], dtype=T.dtype), atol=1e-5)
    assert torch.allclose(T[:3, 2], torch.tensor([1.0, 0.0, 0.0], dtype=T.dtype), atol=1e-5)


def _ds(root, split="train", **kw):
    return NuScenesSequences(
        NuScenesIndex(root, "v1.0-mini"), split, root / "bevlab" / "pon_labels", **kw
    )


def test_sample_image_K_pose_chain_and_labels(nusc_root):
    ds = _ds(
        nusc_root, size=(80, 40), targets=TargetConfig(offsets=(-1, 0, 1, 2)), target_frames="all"
    )
    assert len(ds) == KEYFRAMES  # keyframes of the PON-train scene only
    s = ds[0]
    assert s["image"].shape == (3, 40, 80)
    # OpenCV pixel centres: c' = (c + 0.5) * s - 0.5
    assert torch.allclose(s["K"][0, 0], torch.tensor(FX * 80 / W))
    assert torch.allclose(s["K"][1, 2], torch.tensor((H / 2 + 0.5) * 40 / H - 0.5))
    # offsets -1, 0, 1, 2 around the first keyframe: clipped to frames 0, 0, 1, 2
    assert torch.allclose(s["T_ref_tgt"][:, 2, 3], torch.tensor([0.0, 0.0, 1.0, 2.0]), atol=1e-5)
    assert s["tgt_depth"].shape == (4, 40, 80) and torch.allclose(
        s["tgt_depth"], torch.tensor(10.0)
    )
    sem, ok = s["tgt_semantics"], s["tgt_valid"]
    assert sem.shape == (4, 14, 40, 80)
    assert not ok[:, :10].any() and ok[:, 10:].all()  # top quarter ignored (255)
    assert sem[0, 4, 30, 60] and sem[0, 0, 30, 10] and not sem[0, 4, 30, 10]  # car right, road left
    assert s["bev_target"].shape == (14, 196, 200)
    lab = _ds(nusc_root, with_targets=False)[1]
    assert lab["bev_target"][4, 10, 100] and not lab["bev_target"][4, 10, 99]
    assert not lab["bev_valid"][0].any() and lab["bev_valid"][1:].all()


def test_target_offsets_count_keyframes_by_default(nusc_root):
    targets = TargetConfig(offsets=(-1, 0, 1, 2))
    ds = _ds(nusc_root, size=(80, 40), targets=targets)
    # around the 2nd of 3 keyframes: keyframes 0, 1, 2 and 2 (clipped), 1 + SWEEPS frames
    # apart; the ego drives 1 m a frame, a frame every 83.333 ms
    assert KEYFRAMES == 3
    s = ds[1]
    step = 1.0 + SWEEPS
    assert torch.allclose(s["T_ref_tgt"][:, 2, 3], torch.tensor([-step, 0, step, step]), atol=1e-5)
    dt = step * 0.083333
    assert torch.allclose(s["tgt_dt"], torch.tensor([-dt, 0.0, dt, dt]), atol=1e-4)
    with pytest.raises(ValueError, match="dataset.target_frames: expected one of"):
        _ds(nusc_root, targets=targets, target_frames="sweeps")


def test_relative_poses_are_exact_kilometres_from_the_map_origin(nusc_root, tmp_path):
    """nuScenes' global frame puts egos up to ~3 km from the origin; relative poses are
    composed in float64 (float32 keeps ~0.25 mm there, before any product)."""
    import json
    import shutil

    far = tmp_path / "far"
    shutil.copytree(nusc_root, far, ignore=shutil.ignore_patterns("bevlab"))
    table = far / "v1.0-mini" / "ego_pose.json"
    poses = json.loads(table.read_text())
    for p in poses:
        p["translation"] = [p["translation"][0] + 2987.123457, p["translation"][1] - 1234.5, 0.0]
    table.write_text(json.dumps(poses))
    (far / "bevlab").symlink_to(nusc_root / "bevlab")
    frames = NuScenesIndex(far, "v1.0-mini").scenes["scene-0061"]
    assert frames[0].T_world_cam.dtype == torch.float64
    targets = TargetConfig(offsets=(-1, 0, 1, 2))
    near, shifted = (_ds(r, size=(80, 40), targets=targets)[1] for r in (nusc_root, far))
    assert shifted["T_ref_tgt"].dtype == torch.float32
    assert (shifted["T_ref_tgt"] - near["T_ref_tgt"]).abs().max() < 1e-6


def test_label_fraction_counts_40_keyframes_a_scene(nusc_root):
    ds = _ds(nusc_root, with_targets=False)
    refs = label_fraction(ds.index, 0.05, "first", frames_per_sequence=40)
    assert refs == ds.index[:2]  # int(0.05 * 40) = 2 first keyframes
    assert len(label_fraction(ds.index, 0.40, "first", frames_per_sequence=40)) == KEYFRAMES


def test_missing_dataset_names_root_and_what_is_missing(tmp_path):
    with pytest.raises(
        FileNotFoundError,
        match=r"nuScenes not found at .*missing \[.*scene.json.*dataset=synthetic_nuscenes",
    ):
        NuScenesIndex(tmp_path, "v1.0-trainval")


def test_missing_trainval_names_the_version_on_disk(nusc_root):
    with pytest.raises(
        FileNotFoundError, match=r"this root holds v1.0-mini: set dataset.version=v1.0-mini;"
    ):
        NuScenesIndex(nusc_root, "v1.0-trainval")


def test_pv_ground_truth_is_refused(nusc_root):
    with pytest.raises(ValueError, match=r"pv_source=gt: nuScenes has no perspective-view"):
        _ds(nusc_root, targets=TargetConfig(pv_source="gt"))


def test_missing_depth_names_the_folder(nusc_root, tmp_path):
    import shutil

    root = tmp_path / "n"
    shutil.copytree(nusc_root, root)
    shutil.rmtree(root / "bevlab" / "depth")
    with pytest.raises(
        FileNotFoundError,
        match=r"no precomputed depth for RendBEV.*python -m bevlab.data.prepare depth",
    ):
        _ds(root)


def test_partial_dataset_stops_with_what_is_missing_and_the_command(nusc_root, tmp_path):
    import shutil

    root = tmp_path / "n"
    shutil.copytree(nusc_root, root)
    (root / "bevlab" / "pon_labels" / "sd_cam_0_3.png").unlink()
    with pytest.raises(
        FileNotFoundError,
        match=r"PON BEV labels in .*: 1 of 3 files missing \(e.g. \['.*sd_cam_0_3.png'\]\); "
        r"python -m bevlab.data.prepare nuscenes_labels --root .* --version v1.0-mini, or "
        r"set dataset.labels_root to the folder of labels made by PON's script$",
    ):
        _ds(root, with_targets=False)
    (root / "bevlab" / "depth" / "metric3d_giant2" / "sd_cam_0_4.png").unlink()
    with pytest.raises(
        FileNotFoundError,
        match=r"depth in .*metric3d_giant2: 1 of 7 files missing .*sd_cam_0_4.png.*prepare depth "
        r"--root .* --name metric3d_giant2",
    ):
        _ds(root, load_bev=False, targets=TargetConfig(offsets=(-1, 0, 1)), target_frames="all")
    # targets counted in keyframes never read the sweep
    _ds(root, load_bev=False, targets=TargetConfig(offsets=(-1, 0, 1)))
    shutil.rmtree(root / "bevlab" / "pv")
    with pytest.raises(
        FileNotFoundError, match=r"no precomputed pv for RendBEV.*prepare pv --root"
    ):
        _ds(root, load_bev=False)


def test_grid_other_than_pons_label_grid_is_refused(nusc_root):
    """The recipe's grid is PON's label grid (cell centres on PON's cell points); a grid
    half a cell off (cells starting at 1 m and 25 m) is named, not trained on."""
    from omegaconf import OmegaConf

    from bevlab.data.nuscenes import PON_GRID
    from bevlab.geometry import BEVGrid

    cfg = OmegaConf.load(ROOT / "src" / "bevlab" / "conf" / "dataset" / "nuscenes.yaml").grid
    assert BEVGrid(cfg.x, cfg.y, cfg.resolution, cfg.z) == PON_GRID
    with pytest.raises(ValueError, match=r"dataset.grid: PON's labels are x \[0.875, 49.875\]"):
        NuScenesDataModule(str(nusc_root), "v1.0-mini", grid=BEVGrid((1, 50), (25, -25), 0.25))


def test_datamodule_splits(nusc_root):
    dm = NuScenesDataModule(
        str(nusc_root),
        "v1.0-mini",
        size=(64, 32),
        mode="supervised",
        label_fraction=0.05,
        batch_size=2,
        num_workers=0,
    )
    dm.setup("fit")
    assert len(dm.train_set) == 2 and len(dm.val_set) == KEYFRAMES
    batch = next(iter(dm.val_dataloader()))
    assert batch["bev_target"].shape == (2, 14, 196, 200) and "tgt_semantics" in batch


@pytest.mark.slow  # every nuScenes recipe runs so in tests/test_real_experiments.py (slow)
def test_recipe_runs_end_to_end_on_the_fixture(nusc_root, tmp_path):
    cmd = [
        sys.executable,
        str(ROOT / "src" / "train.py"),
        "+experiment=nuscenes_5pct",
        "profile=smoke",
        f"dataset.root={nusc_root}",
        "dataset.version=v1.0-mini",
        "dataset.image_size=[64,32]",
        "ablation/offsets=t-1_t+1",
        f"paths.output_dir={tmp_path}/out",
    ]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "finetune" in r.stdout and "val IoU (nuscenes" in r.stdout


def test_density_field_trains_on_the_fixture(nusc_root, tmp_path):
    """The density field's self-supervision reads nuScenes like the synthetic world: target
    images of t-1 and t+1 beside each keyframe, depth of the reference frame for its error."""
    from bevlab.jobs import train
    from tests.helpers import smoke_config

    cfg = smoke_config(
        tmp_path,
        [
            "+experiment=density_field",
            "dataset=nuscenes",
            f"dataset.root={nusc_root}",
            "dataset.version=v1.0-mini",
            "dataset.image_size=[64,32]",
        ],
    )
    m = train(cfg, tmp_path)
    assert m["step"] == 4 and m["val/depth/abs_rel"] >= 0


def test_the_official_devkit_loads_the_fixture(nusc_root):
    nuscenes = pytest.importorskip("nuscenes.nuscenes", reason="nuscenes-devkit not installed")
    n = nuscenes.NuScenes(version="v1.0-mini", dataroot=str(nusc_root), verbose=False)
    ours = NuScenesIndex(nusc_root, "v1.0-mini").scenes["scene-0061"]
    first = n.get("sample", n.scene[0]["first_sample_token"])
    sd = n.get("sample_data", first["data"]["CAM_FRONT"])
    assert sd["token"] == ours[0].token and Path(n.get_sample_data_path(sd["token"])).is_file()
    _, _, K = n.get_sample_data(sd["token"])
    assert torch.allclose(torch.tensor(K, dtype=torch.float32), ours[0].K)
    chain, tok = [], sd["token"]
    while tok:
        chain.append(tok)
        tok = n.get("sample_data", tok)["next"]
    assert chain == [f.token for f in ours]
