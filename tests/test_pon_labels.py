"""PON label generation (``python -m bevlab.data.prepare nuscenes_labels``) on the nuScenes
fixture: one drivable-area polygon, one walkway with a hole, a car box, an animal box and a
LiDAR wall, against labels computed by hand from those shapes."""

import shutil

import numpy as np
import pytest
import torch

from bevlab.data.encodings import decode_multilabel, read_png
from bevlab.data.nuscenes import PON_CLASSES
from bevlab.data.pon_labels import PON_GRID, load_map_layers
from bevlab.data.prepare import main
from tests.fixtures import nuscenes as fx
from tests.helpers import refused


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    root = fx.write_nuscenes(tmp_path_factory.mktemp("nuscenes"))
    out = root / "generated"
    args = ["nuscenes_labels", "--root", str(root), "--version", "v1.0-mini", "--out", str(out)]
    assert main([*args, "--workers", "2"]) == 0
    return root, out, args


def _inside(v, lo, hi):
    return (v > lo) & (v < hi)


def expected(ego_x: float):
    """Labels of a keyframe whose ego is at global x = ego_x, from the fixture's shapes:
    cell centres z ahead of the camera and y to its left (= global y)."""
    c = PON_GRID.cell_centres(dtype=torch.float64).numpy()
    z, y = c[..., 0], c[..., 1]
    gx = ego_x + fx.CAM_IN_EGO[0] + z  # the cell's global x
    lab = np.zeros((len(PON_CLASSES), *PON_GRID.shape), bool)
    x0, x1, y0, y1 = fx.DRIVABLE
    lab[0] = _inside(gx, x0, x1) & _inside(y, y0, y1)
    (x0, x1, y0, y1), (h0, h1, k0, k1) = fx.WALKWAY, fx.WALKWAY_HOLE
    lab[2] = _inside(gx, x0, x1) & _inside(y, y0, y1) & ~(_inside(gx, h0, h1) & _inside(y, k0, k1))
    (cx, cy, _), (w, length, _) = fx.CAR
    ex = gx - ego_x  # ego-frame x of the cell
    lab[4] = _inside(ex, cx - length / 2, cx + length / 2) & _inside(y, cy - w / 2, cy + w / 2)
    (ax, ay, _), (w, length, _) = fx.ANIMAL
    invalid = _inside(ex, ax - length / 2, ax + length / 2) & _inside(y, ay - w / 2, ay + w / 2)
    u = -y / z * fx.FX + fx.W / 2
    invalid |= (u < 0) | (u >= fx.W)  # outside the field of view
    invalid |= z > fx.WALL_Z  # behind the LiDAR wall
    return lab, ~invalid


@pytest.mark.parametrize("k", [0, 2])
def test_labels_match_the_hand_computed_shapes(generated, k):
    _, out, _ = generated
    j = k * (1 + fx.SWEEPS)  # the keyframe's index in the CAM_FRONT chain; ego x = j
    path = out / f"sd_cam_0_{j}.png"
    labels, valid = decode_multilabel(read_png(path), len(PON_CLASSES), path)
    want, want_valid = expected(float(j))
    assert want[0].sum() > 100 and want[2].sum() > 50 and want[4].sum() > 50  # shapes in view
    assert (valid.numpy() == want_valid).all()
    for c, name in enumerate(PON_CLASSES):
        assert (labels[c].numpy() == want[c]).all(), name


def test_every_keyframe_once_and_rerun_resumes(generated, capsys):
    root, out, args = generated
    assert len(list(out.glob("*.png"))) == len(fx.SCENES) * fx.KEYFRAMES
    (out / "sd_cam_0_3.png").unlink()
    stamp = (out / "sd_cam_0_0.png").stat().st_mtime_ns
    capsys.readouterr()
    assert main([*args, "--workers", "1"]) == 0
    assert f"{len(fx.SCENES) * fx.KEYFRAMES - 1} already in" in capsys.readouterr().out
    assert (out / "sd_cam_0_3.png").is_file() and (
        out / "sd_cam_0_0.png"
    ).stat().st_mtime_ns == stamp


def test_map_expansion_before_1_3_reads_the_same(generated, tmp_path):
    root, _, _ = generated
    new = load_map_layers(root / "maps" / "expansion" / "singapore-onenorth.json")
    old = load_map_layers(fx.write_map_expansion(tmp_path, version=None))
    for layer in new:
        assert [p.wkt for p in old[layer]] == [p.wkt for p in new[layer]], layer
    assert len(new["drivable_area"]) == 1 and len(new["walkway"][0].interiors) == 1


def test_missing_map_expansion_says_what_to_download(generated, tmp_path, capsys):
    root, _, _ = generated
    copy = tmp_path / "n"
    shutil.copytree(root, copy, ignore=shutil.ignore_patterns("generated"))
    shutil.rmtree(copy / "maps" / "expansion")
    refused(capsys, ["nuscenes_labels", "--root", str(copy), "--version", "v1.0-mini"],
            r"singapore-onenorth.json: missing; download the nuScenes map expansion")  # fmt: skip


def test_the_reader_trains_on_generated_labels(generated):
    from bevlab.data.nuscenes import NuScenesIndex, NuScenesSequences

    root, out, _ = generated
    s = NuScenesSequences(NuScenesIndex(root, "v1.0-mini"), "train", out, with_targets=False)[0]
    want, want_valid = expected(0.0)
    assert (s["bev_valid"].numpy() == want_valid).all() and (s["bev_target"].numpy() == want).all()
