"""``python -m bevlab.data.prepare depth`` on the nuScenes fixture with a stand-in Metric3D
(a local hub folder whose model predicts a constant canonical depth)."""

import shutil

import pytest
import torch

from bevlab.data.depth_store import DepthStore
from bevlab.data.nuscenes import NuScenesIndex
from bevlab.data.prepare import main
from bevlab.data.prepare_depth import CANONICAL_FOCAL, INPUT_HW
from tests.fixtures.nuscenes import FX, H, W, write_nuscenes
from tests.helpers import refused

HUBCONF = '''
import torch


class Net(torch.nn.Module):
    """Predicts 5 x w m at the canonical focal length for every input pixel."""

    def __init__(self):
        super().__init__()
        self.w = torch.nn.Parameter(torch.ones(1))

    def inference(self, data):
        x = data["input"]
        assert x.shape[-2:] == (616, 1064)
        return torch.full((1, 1, *x.shape[-2:]), 5.0) * self.w, None, {}


def metric3d_vit_small(pretrain=False, **kwargs):
    return Net()


metric3d_vit_giant2 = metric3d_vit_small
'''


@pytest.fixture()
def setup(tmp_path):
    root = write_nuscenes(tmp_path / "nuscenes")
    hub = tmp_path / "Metric3D"
    hub.mkdir()
    (hub / "hubconf.py").write_text(HUBCONF)
    ckpt = tmp_path / "m3d.pth"
    torch.save({"model_state_dict": {"w": torch.tensor([2.0])}}, ckpt)
    return root, hub, ckpt


def _args(root, hub, ckpt, *extra):
    return [
        "depth",
        "--root",
        str(root),
        "--version",
        "v1.0-mini",
        "--hub",
        str(hub),
        "--checkpoint",
        str(ckpt),
        "--name",
        "m3d_test",
        *extra,
    ]


def test_every_frame_gets_metric_depth_by_the_canonical_focal_rule(setup):
    root, hub, ckpt = setup
    assert main(_args(root, hub, ckpt)) == 0
    store = DepthStore(root / "bevlab" / "depth" / "m3d_test")
    assert store.format == "npy_float16" and store.meta["model"] == "metric3d_vit_giant2"
    frames = [f for fs in NuScenesIndex(root, "v1.0-mini").scenes.values() for f in fs]
    s = min(INPUT_HW[0] / H, INPUT_HW[1] / W)
    expected = 10.0 * FX * s / CANONICAL_FOCAL  # 5 x w=2 at fx_scaled / 1000
    for f in frames:
        d = store.read(f.token)
        assert d.shape == (H, W)
        assert torch.allclose(d, torch.tensor(expected), rtol=1e-2), (d.mean(), expected)
    # resumable: a second run finds every frame stored and needs no model at all
    shutil.rmtree(hub)
    assert main(_args(root, hub, ckpt)) == 0


def test_checkpoint_without_the_models_weights_is_refused(setup, tmp_path, capsys):
    root, hub, _ = setup
    bad = tmp_path / "empty.pth"
    torch.save({"model_state_dict": {}}, bad)
    refused(capsys, _args(root, hub, bad),
            r"empty.pth: 1 weights of metric3d_vit_giant2 are not in the checkpoint.*'w'")  # fmt: skip


def test_missing_hub_checkpoint_or_changed_format_say_what_to_do(setup, tmp_path, capsys):
    root, hub, ckpt = setup
    refused(capsys, _args(root, tmp_path / "nohub", ckpt),
            r"--hub .*nohub: no hubconf.py.*YvanYin/Metric3D")  # fmt: skip
    refused(capsys, _args(root, hub, tmp_path / "none.pth"), r"--checkpoint .*none.pth: missing")
    assert not (root / "bevlab" / "depth" / "m3d_test").exists()  # nothing written on failure
    assert main(_args(root, hub, ckpt)) == 0
    refused(capsys, _args(root, hub, ckpt, "--format", "png_uint16"),
            r"this folder holds .*npy_float16.*asks for .*png_uint16")  # fmt: skip


def test_missing_trainval_suggests_the_version_on_disk(setup, tmp_path, capsys):
    root, hub, ckpt = setup
    argv = ["depth", "--root", str(root), "--version", "v1.0-trainval"]
    refused(capsys, [*argv, "--hub", str(hub), "--checkpoint", str(ckpt)],
            r"missing .*v1.0-trainval.*this root holds v1.0-mini: set --version=v1.0-mini")  # fmt: skip


def test_kitti360_frames_with_a_pose_get_depth_the_reader_finds(setup, tmp_path):
    from bevlab.data.kitti360 import Kitti360Sequences
    from bevlab.data.kitti360_index import Kitti360Index
    from bevlab.geometry import BEVGrid
    from tests.fixtures import kitti360 as fx

    _, hub, ckpt = setup
    root = fx.write_kitti360(tmp_path / "kitti360")
    args = ["depth", "--dataset", "kitti360", "--root", str(root), "--hub", str(hub)]
    assert main([*args, "--checkpoint", str(ckpt), "--name", "m3d_test"]) == 0
    store = DepthStore(root / "bevlab" / "depth" / "m3d_test")
    seq, frame = fx.NO_POSE
    assert not store.path(f"{seq}/{frame:010d}").exists()  # no pose: never rendered
    s = min(INPUT_HW[0] / fx.H, INPUT_HW[1] / fx.W)
    expected = 10.0 * fx.FX * s / CANONICAL_FOCAL
    r = 25 / 42  # 8 SkyEye cells
    ds = Kitti360Sequences(
        Kitti360Index(root, root / "KITTI-360-BEV"), "val",
        BEVGrid(x=(0.0, 88 * r), y=(48 * r, -48 * r), resolution=r),
        depth_source="m3d_test", pv_to_bev={"road": "road"}, size=(fx.W, fx.H),
    )  # fmt: skip
    assert torch.allclose(ds[0]["tgt_depth"], torch.tensor(expected), rtol=1e-2)


def test_lidar_depth_projects_the_nearest_sweep_with_no_network(tmp_path, capsys):
    """The fixture's LiDAR is a wall 30 m ahead of the camera at ground height: a keyframe
    sees it at z = 30 m on row round(1.5 / 30 fx + cy); a sweep 1 m further on takes the
    keyframe's sweep (nearest in time) and sees it 29 m away, one row lower."""
    from tests.fixtures import nuscenes as fx

    root = write_nuscenes(tmp_path / "nuscenes")
    argv = ["depth", "--source", "lidar", "--root", str(root), "--version", "v1.0-mini"]
    assert main(argv) == 0
    store = DepthStore(root / "bevlab" / "depth" / "lidar")
    assert store.meta["model"] == "lidar"
    for token, z in (("sd_cam_0_0", fx.WALL_Z), ("sd_cam_0_1", fx.WALL_Z - 1.0)):
        d = store.read(token)
        assert d.shape == (H, W)
        rows = torch.nonzero(d > 0)[:, 0].unique().tolist()
        assert rows == [round(1.5 / z * FX + H / 2)], (token, rows)
        assert (d[d > 0] == z).all() and (d > 0).sum() == W
    s = NuScenesIndex(root, "v1.0-mini")
    from bevlab.data.nuscenes import NuScenesSequences

    ds = NuScenesSequences(s, "train", root / "bevlab" / "pon_labels", size=(W, H),
                           depth_source="lidar")  # fmt: skip
    assert ds[0]["tgt_valid"].any() and ds[0]["tgt_valid"].float().mean() < 0.05  # sparse
    assert main(argv) == 0 and "already in" in capsys.readouterr().out  # resumes
    refused(capsys, ["depth", "--dataset", "kitti360", *argv[1:]], r"--source lidar: nuScenes")
