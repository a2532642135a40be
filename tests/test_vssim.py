"""VS-Sim layout: CARLA encodings and frames, the world's export read back by the adapter,
and clear errors."""

import json
import math

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from bevlab.data.frames import TargetConfig
from bevlab.data.synthetic import SyntheticSequences
from bevlab.data.vssim import VSSimSequences, tag_lut
from bevlab.formats import carla
from bevlab.geometry import BEVGrid
from bevlab.geometry.rig import t_bev_cam_from_mount
from bevlab.world.export_vssim import export
from bevlab.world.generate import cache_root
from bevlab.world.spec import DatasetSpec
from tests.helpers import smoke_cache, smoke_config

F = np.diag([1.0, -1.0, 1.0])


def carla_matrix(x, y, z, pitch, yaw, roll) -> np.ndarray:
    """carla.Transform.get_matrix() as CARLA's client examples write it (UE, left-handed)."""
    cy, sy = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    cr, sr = math.cos(math.radians(roll)), math.sin(math.radians(roll))
    cp, sp = math.cos(math.radians(pitch)), math.sin(math.radians(pitch))
    return np.array([
        [cp * cy, cy * sp * sr - sy * cr, -cy * sp * cr - sy * sr, x],
        [cp * sy, sy * sp * sr + cy * cr, -sy * sp * cr + cy * sr, y],
        [sp, -cp * sr, cp * cr, z],
        [0, 0, 0, 1],
    ])  # fmt: skip


T = {"x": 1.2, "y": -0.45, "z": 1.55, "pitch": 7.0, "yaw": -12.0, "roll": 4.0}


def test_transform_is_carlas_matrix_in_right_handed_axes():
    M = carla_matrix(**T)
    ours = carla.transform(T).numpy()
    F4 = np.diag([1.0, -1.0, 1.0, 1.0])
    assert np.allclose(ours, F4 @ M @ F4, atol=1e-9)
    assert carla.from_pose(carla.transform(T)) == pytest.approx(T)


def test_camera_pose_signs_and_the_rig_convention():
    axis = lambda t: carla.camera_pose(t)[:3, :3].numpy()  # noqa: E731
    zero = dict.fromkeys(T, 0.0) | {"z": 1.5}
    assert axis(zero) @ [0, 0, 1] == pytest.approx([1, 0, 0])  # optical axis forward
    assert (axis(zero | {"pitch": 10.0}) @ [0, 0, 1])[2] > 0  # pitch > 0 looks up
    assert (axis(zero | {"yaw": 10.0}) @ [0, 0, 1])[1] < 0  # CARLA yaw > 0 turns right
    assert (axis(zero | {"roll": 5.0}) @ [1, 0, 0])[2] < 0  # roll > 0: right side goes down
    mount = t_bev_cam_from_mount(T["z"], T["roll"], T["pitch"], -T["yaw"], T["x"], -T["y"],
                                 dtype=torch.float64)  # fmt: skip
    assert torch.allclose(carla.camera_pose(T), mount, atol=1e-9)
    assert carla.from_camera_pose(carla.camera_pose(T)) == pytest.approx(T)


def test_carla_depth_code():
    rgb = np.array([[[0, 0, 1], [255, 255, 255], [10, 2, 0]]], np.uint8)
    d = carla.decode_depth(rgb)
    assert d[0, 0].item() == pytest.approx(1000 * 65536 / (256**3 - 1))
    assert d[0, 1].item() == 0.0  # the far plane: nothing hit
    assert d[0, 2].item() == pytest.approx(1000 * (10 + 512) / (256**3 - 1))
    depth = torch.tensor([[0.0, 0.7, 12.345, 999.0]])
    back = carla.decode_depth(carla.encode_depth(depth))
    assert torch.allclose(back, depth, atol=1000 / 256**3)


def test_old_tags_map_every_vehicle_to_car():
    names = ["road", "car", "truck"]
    new, old = tag_lut("new", names), tag_lut("old", names)
    assert new[carla.TAGS["new"].index("truck")] == 2 and new[carla.TAGS["new"].index("bus")] == 2
    assert (
        old[carla.TAGS["old"].index("vehicles")] == 1 and old[carla.TAGS["old"].index("road")] == 0
    )
    assert new[carla.TAGS["new"].index("sky")] == 255
    with pytest.raises(ValueError, match="dataset.carla_tags: expected one of"):
        tag_lut("0.9.9", names)


VIEWS = ["vssim_default", "vssim_top_left", "vssim_pitch_p10"]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("vssim")
    cfg = smoke_config(tmp, ["dataset=synthetic_vssim"], cache=smoke_cache())
    world = OmegaConf.to_container(cfg.dataset.world, resolve=True)
    export(world, smoke_cache(), tmp / "vssim", VIEWS, workers=1)
    return tmp, world, cfg


def test_export_is_read_back_as_the_world(exported):
    tmp, world, cfg = exported
    g = cfg.dataset.grid
    grid = BEVGrid(x=tuple(g.x), y=tuple(g.y), resolution=g.resolution)
    names = list(cfg.dataset.class_names)
    targets = TargetConfig(offsets=(-1, 0, 1), depth_source="gt", pv_source="gt")
    assert json.loads((tmp / "vssim" / "viewpoints.json").read_text()).keys() == {
        "default", "top_left", "pitch_p10"}  # fmt: skip
    for rig in VIEWS:
        ours = SyntheticSequences(
            cache_root(smoke_cache(), DatasetSpec.from_dict({**world, "rig": rig})), "val", targets
        )
        theirs = VSSimSequences(tmp / "vssim", "val", [rig.removeprefix("vssim_")], names, grid,
                                targets)  # fmt: skip
        assert len(theirs) == len(ours) > 0
        a, b = ours[1], theirs[1]
        assert torch.equal(a["image"], b["image"]) and torch.allclose(a["K"], b["K"])
        assert torch.allclose(a["T_bev_cam"], b["T_bev_cam"], atol=1e-5)
        assert torch.equal(a["bev_target"], b["bev_target"])
        assert torch.equal(a["bev_valid"], b["bev_valid"])
        assert torch.equal(a["tgt_semantics"], b["tgt_semantics"])
        assert torch.allclose(a["tgt_depth"], b["tgt_depth"], atol=1e-3)
        assert torch.allclose(a["T_ref_tgt"], b["T_ref_tgt"], atol=1e-4)
        assert b["meta"]["viewpoint"] == rig.removeprefix("vssim_")


def test_missing_vssim_says_what_is_missing_and_what_to_do(tmp_path):
    grid = BEVGrid(x=(1.0, 33.0), y=(16.0, -16.0), resolution=0.5)
    with pytest.raises(
        FileNotFoundError,
        match=r"VS-Sim not found at .*missing \[.*viewpoints.json.*export_vssim.*dataset=synthetic_vssim",
    ):
        VSSimSequences(tmp_path, "train", ["default"], ["road"], grid)


def test_unknown_viewpoint_and_misaligned_grid_are_named(exported):
    tmp, _, cfg = exported
    grid = BEVGrid(x=(1.0, 33.0), y=(16.0, -16.0), resolution=0.5)
    with pytest.raises(FileNotFoundError, match=r"viewpoint 'pitch_m5'"):
        VSSimSequences(tmp / "vssim", "val", ["pitch_m5"], ["road"], grid)
    with pytest.raises(ValueError, match=r"bev.json: the BEV masks' grid .* does not contain"):
        VSSimSequences(tmp / "vssim", "val", ["default"], ["road"],
                       BEVGrid(x=(1.25, 32.75), y=(16.0, -16.0), resolution=0.5))  # fmt: skip
    with pytest.raises(ValueError, match=r"bev.json: the BEV masks' grid .* does not contain"):
        VSSimSequences(tmp / "vssim", "val", ["default"], ["road"],
                       BEVGrid(x=(1.0, 40.0), y=(16.0, -16.0), resolution=0.5))  # fmt: skip


def test_vssim_recipe_trains_on_the_exported_layout(exported):
    from bevlab.jobs import train

    tmp, _, _ = exported
    run = tmp / "run"
    run.mkdir()
    cfg = smoke_config(tmp, ["+experiment=vssim_default", f"dataset.root={tmp}/vssim",
                             "eval.viewpoints=[vssim_default,vssim_pitch_p10]"],
                       cache=smoke_cache())  # fmt: skip
    assert cfg.dataset.kind == "vssim"
    m = train(cfg, run)
    assert m["step"] == 4 and "viewpoint/vssim_pitch_p10/mIoU" in m
