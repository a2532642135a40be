"""PON label generation (``python -m bevlab.data.prepare nuscenes_labels``) on the nuScenes
fixture (a rectangle and a U-shaped drivable area, a walkway with a hole, a yawed car and
pedestrian, an animal box, a LiDAR wall) against labels made PON's way: the steps of PON's
``scripts/make_nuscenes_labels.py`` written out here with the nuScenes devkit's tables,
boxes and map API, pyquaternion and OpenCV, independent of ``bevlab.data.pon_labels``."""

import json
import shutil

import cv2
import numpy as np
import pytest
import torch
from shapely import affinity, geometry
from shapely.strtree import STRtree

from bevlab.data.nuscenes import PON_CLASSES
from bevlab.data.pon_labels import PON_GRID, load_map_layers
from bevlab.data.prepare import main
from bevlab.formats.encodings import decode_multilabel, read_png
from tests.fixtures import nuscenes as fx
from tests.helpers import refused

EXTENTS, RES = (-25.0, 1.0, 25.0, 50.0), 0.25  # PON's configs/datasets/nuscenes.yml


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    root = fx.write_nuscenes(tmp_path_factory.mktemp("nuscenes"))
    out = root / "generated"
    args = ["nuscenes_labels", "--root", str(root), "--version", "v1.0-mini", "--out", str(out)]
    assert main([*args, "--workers", "2"]) == 0
    poly = root / "generated_poly"
    assert main([*args[:-1], str(poly), "--fill", "poly", "--workers", "1"]) == 0
    return root, out, args, poly


@pytest.fixture(scope="module")
def pon_way(generated):
    """token -> (H, W) int labels of every CAM_FRONT keyframe, per fill, made PON's way."""
    from nuscenes.eval.detection.utils import category_to_detection_name
    from nuscenes.map_expansion.map_api import NuScenesMap
    from nuscenes.nuscenes import NuScenes
    from nuscenes.utils.data_classes import LidarPointCloud
    from pyquaternion import Quaternion

    root = generated[0]
    nusc = NuScenes("v1.0-mini", str(root), verbose=False)
    nmap = NuScenesMap(str(root), "singapore-onenorth")
    layers = {}
    for layer in ("drivable_area", "ped_crossing", "walkway", "carpark_area"):
        polys = []
        for record in getattr(nmap, layer):
            tokens = (
                record["polygon_tokens"] if layer == "drivable_area" else [record["polygon_token"]]
            )
            polys += [p for p in map(nmap.extract_polygon, tokens) if p.is_valid]
        layers[layer] = (STRtree(polys), polys)
    detection = ["car", "truck", "bus", "trailer", "construction_vehicle", "pedestrian",
                 "motorcycle", "bicycle", "traffic_cone", "barrier"]  # fmt: skip

    def matrix(record):
        T = np.eye(4)
        T[:3, :3] = Quaternion(record["rotation"]).rotation_matrix
        T[:3, 3] = record["translation"]
        return T

    def sensor_to_global(sd):
        pose, calib = (nusc.get(t, sd[f"{t}_token"]) for t in ("ego_pose", "calibrated_sensor"))
        return matrix(pose) @ matrix(calib)

    def render(mask, coords, fill, value=1):
        if len(coords) == 0:
            return
        pts = (
            np.ascontiguousarray((np.asarray(coords) - EXTENTS[:2]) / RES).round().astype(np.int32)
        )
        if fill == "convex":
            cv2.fillConvexPoly(mask, pts, value)
        else:
            cv2.fillPoly(mask, [pts], value)

    def render_shape(mask, shape, fill):
        if shape.geom_type == "Polygon":
            render(mask, shape.exterior.coords, fill)
            for hole in shape.interiors:
                render(mask, hole.coords, fill, 0)
        elif hasattr(shape, "geoms"):
            for part in shape.geoms:
                render_shape(mask, part, fill)

    def labels(sd, fill):
        tfm = sensor_to_global(sd)[[0, 1, 3]][:, [0, 2, 3]]
        inv = np.linalg.inv(tfm)
        a, b, tx, c, d, ty = tfm.flatten()[:6]
        patch = affinity.affine_transform(geometry.box(*EXTENTS), [a, b, c, d, tx, ty])
        a, b, tx, c, d, ty = inv.flatten()[:6]
        masks = np.zeros((len(PON_CLASSES) + 1, 196, 200), np.uint8)
        for bit, (tree, polys) in enumerate(layers.values()):
            for i in sorted(tree.query(patch).tolist()):
                local = affinity.affine_transform(
                    polys[i].intersection(patch), [a, b, c, d, tx, ty]
                )
                render_shape(masks[bit], local, fill)
        for box in nusc.get_boxes(sd["token"]):
            name = category_to_detection_name(box.name)
            cls = 4 + detection.index(name) if name in detection else -1
            corners = box.bottom_corners()[:2]
            render(masks[cls], (inv[:2, :2] @ corners).T + inv[:2, 2], fill)
        masks = masks.astype(bool)
        intrinsics = np.array(nusc.get("calibrated_sensor", sd["calibrated_sensor_token"])[
            "camera_intrinsic"])  # fmt: skip
        x1, z1, x2, z2 = EXTENTS
        x, z = np.arange(x1, x2, RES), np.arange(z1, z2, RES)
        u = x / z[:, None] * intrinsics[0, 0] + intrinsics[0, 2]
        masks[-1] |= ~((u >= 0) & (u < sd["width"]))
        lidar = nusc.get("sample_data", nusc.get("sample", sd["sample_token"])["data"]["LIDAR_TOP"])
        pts = LidarPointCloud.from_file(str(root / lidar["filename"])).points[:3].T
        T = sensor_to_global(lidar)
        pts = pts @ T[:3, :3].T + T[:3, 3]
        T = np.linalg.inv(sensor_to_global(sd))
        pts = pts @ T[:3, :3].T + T[:3, 3]
        ray_width, offset = RES / z2, x1 / (RES / z2)
        rays = int((x2 - x1) / ray_width)
        with np.errstate(divide="ignore", invalid="ignore"):
            ray = np.round(pts[:, 0] / pts[:, 2] / ray_width - offset)
        keep = (ray > 0) & (ray < rays) & (pts[:, 2] > 0)
        far = np.zeros(rays)
        np.maximum.at(far, ray[keep].astype(np.int32), pts[keep, 2])
        cell_ray = np.round(x / z[:, None] / ray_width - offset).astype(np.int32)
        masks[-1] |= far[cell_ray] < z[:, None]
        return (masks.astype(np.int32) * (2 ** np.arange(len(masks)))[:, None, None]).sum(0)

    keyframes = [
        sd for sd in nusc.sample_data if sd["is_key_frame"] and sd["channel"] == "CAM_FRONT"
    ]
    return {f: {sd["token"]: labels(sd, f) for sd in keyframes} for f in ("convex", "poly")}


def test_labels_are_pons_bit_for_bit(generated, pon_way):
    _, out, _, poly = generated
    for fill, folder in (("convex", out), ("poly", poly)):
        assert len(pon_way[fill]) == len(fx.SCENES) * fx.KEYFRAMES
        for token, want in pon_way[fill].items():
            got = read_png(folder / f"{token}.png").astype(np.int32)
            assert (got == want).all(), (fill, token, np.argwhere(got != want)[:5].tolist())
    labels, valid = decode_multilabel(read_png(out / "sd_cam_0_0.png"), len(PON_CLASSES))
    for name in ("drivable_area", "walkway", "car", "pedestrian"):  # every shape is in view
        assert labels[PON_CLASSES.index(name)].sum() > 3, name
    assert (~valid).sum() > 1000  # the animal, the field of view, behind the LiDAR wall
    assert json.loads((out / "meta.json").read_text())["fill"] == "convex"


def test_convex_fill_closes_the_u_that_fill_poly_leaves_open(generated, pon_way):
    """PON's released fillConvexPoly fills the gap of the non-convex drivable area; the
    fillPoly fix does not: the two options differ there and only there."""
    token = "sd_cam_0_0"
    convex, poly = (pon_way[f][token] & 1 for f in ("convex", "poly"))
    gap = convex & ~poly
    assert gap.sum() > 50 and not (poly & ~convex).any()
    # the gap is the U's opening: global x 25.6..33.9, y -2.9..3.1 -> camera z, x
    r, c = np.nonzero(gap)
    z, x = EXTENTS[1] + r * RES, EXTENTS[0] + c * RES
    assert (z > 25.6 - 1.7 - 0.5).all() and (np.abs(x) < 3.5).all()


def test_grid_cell_centres_are_pons_cell_points():
    """PON's mask cell (r, c) is the point camera x = -25 + c 0.25, z = 1 + r 0.25."""
    centres = PON_GRID.cell_centres(dtype=torch.float64)
    assert PON_GRID.shape == (196, 200)
    assert torch.allclose(centres[0, 0], torch.tensor([1.0, 25.0], dtype=torch.float64))
    assert torch.allclose(centres[195, 199], torch.tensor([49.75, -24.75], dtype=torch.float64))


def test_another_fill_in_the_same_folder_is_refused(generated, capsys):
    _, out, args, _ = generated
    refused(capsys, [*args, "--fill", "poly"], r"meta.json: this folder holds labels made "
            r"with --fill convex; the command asks for --fill poly")  # fmt: skip


def test_every_keyframe_once_and_rerun_resumes(generated, capsys):
    root, out, args, _ = generated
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
    root = generated[0]
    new = load_map_layers(root / "maps" / "expansion" / "singapore-onenorth.json")
    old = load_map_layers(fx.write_map_expansion(tmp_path, version=None))
    for layer in new:
        assert [p.wkt for p in old[layer]] == [p.wkt for p in new[layer]], layer
    assert len(new["drivable_area"]) == 2 and len(new["walkway"][0].interiors) == 1


def test_missing_map_expansion_says_what_to_download(generated, tmp_path, capsys):
    root = generated[0]
    copy = tmp_path / "n"
    shutil.copytree(root, copy, ignore=shutil.ignore_patterns("generated"))
    shutil.rmtree(copy / "maps" / "expansion")
    refused(capsys, ["nuscenes_labels", "--root", str(copy), "--version", "v1.0-mini"],
            r"singapore-onenorth.json: missing; download the nuScenes map expansion")  # fmt: skip


def test_the_reader_trains_on_generated_labels(generated, pon_way):
    from bevlab.data.nuscenes import NuScenesIndex, NuScenesSequences

    root, out, _, _ = generated
    s = NuScenesSequences(NuScenesIndex(root, "v1.0-mini"), "train", out, with_targets=False)[0]
    packed = pon_way["convex"][s["meta"]["token"]]
    want = (packed[None] >> np.arange(len(PON_CLASSES))[:, None, None]) & 1
    assert (s["bev_valid"].numpy() == ((packed >> len(PON_CLASSES)) & 1 == 0)).all()
    assert (s["bev_target"].numpy() == want.astype(bool)).all()
