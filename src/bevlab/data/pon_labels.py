"""PON's nuScenes BEV labels made from the map expansion, the annotated boxes and the
keyframe's LiDAR (docs/formats.md, "PON nuScenes BEV labels"), one 16-bit PNG per CAM_FRONT
keyframe: ``python -m bevlab.data.prepare nuscenes_labels``, the same bit for bit as PON's
``scripts/make_nuscenes_labels.py`` (tom-roddick/mono-semantic-maps) on the same inputs.

PON's way, which published numbers are computed on: footprints are taken to the camera's
x-z plane by the 2D affine of the camera pose that drops the camera's y (rows x, y, 1 and
columns x, z, 1 of T_global_cam), their vertices rounded to whole cells of
``PON_RESOLUTION`` from the corner (x1, z1) of ``PON_EXTENTS`` and filled with OpenCV:

- ``fill="convex"`` (default): ``cv2.fillConvexPoly``, what PON's released code does; it
  fills a non-convex polygon (real drivable areas) between its outermost edges on each
  row;
- ``fill="poly"``: ``cv2.fillPoly``, an unmerged fix of PON's, right for any polygon.

Bits 0-3: map-expansion polygons of ``MAP_LAYERS`` (valid polygons only, as PON; each
intersected with the view's box in map coordinates, then its exterior filled and its holes
cleared, one polygon after another in the file's order); bits 4-13: the bottom faces of the
keyframe's boxes of the 10 detection classes; bit 14 (invalid): under the boxes of
categories outside them (animals, debris, ...), outside the camera's horizontal field of
view (u = x / z fx + cx not in [0, width)), or occluded (no LiDAR return of the keyframe's
LIDAR_TOP on the cell's ray, rays binned by the rounded x / z in steps of resolution / z2,
at or beyond the cell's depth).

Cells: PON's mask cell (r, c) is the point camera x = x1 + c res, z = z1 + r res (the
rounding puts a vertex on the nearest such point); ``PON_GRID``, bevlab's view of the
labels, has its cell centres on those points (BEV x = camera z 1.0 .. 49.75 m, BEV y =
-camera x 25.0 .. -24.75 m), half a cell (0.125 m) from a grid of the same extent whose
cells start at 1 m and at 25 m.

Map expansion files are read as JSON (``maps/expansion/<location>.json`` from 1.3 on, or
``maps/<location>.json`` before), with ``polygon_token`` or ``polygon_tokens`` on any
layer, so that files the devkit refuses (< 1.3) are read too; geometry by shapely 2.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import shapely
import torch
from shapely import affinity
from shapely.geometry import Polygon, box

from bevlab.data.lidar import apply, read_lidar
from bevlab.data.nuscenes import (
    PON_CLASSES,
    PON_EXTENTS,
    PON_GRID,
    PON_RESOLUTION,
    read_table,
    record_pose,
)
from bevlab.formats.encodings import encode_multilabel

_X1, _Z1, _X2, _Z2 = PON_EXTENTS
FILLS = ("convex", "poly")  # cv2.fillConvexPoly (PON's released code) | cv2.fillPoly
MAP_LAYERS = ("drivable_area", "ped_crossing", "walkway", "carpark_area")  # PON bits 0-3
DETECTION = {  # nuScenes category -> PON class (the devkit's detection classes)
    "vehicle.car": "car", "vehicle.truck": "truck", "vehicle.bus.bendy": "bus",
    "vehicle.bus.rigid": "bus", "vehicle.trailer": "trailer",
    "vehicle.construction": "construction_vehicle", "human.pedestrian.adult": "pedestrian",
    "human.pedestrian.child": "pedestrian", "human.pedestrian.construction_worker": "pedestrian",
    "human.pedestrian.police_officer": "pedestrian", "vehicle.motorcycle": "motorcycle",
    "vehicle.bicycle": "bicycle", "movable_object.trafficcone": "traffic_cone",
    "movable_object.barrier": "barrier",
}  # fmt: skip


def map_path(root: Path, location: str) -> Path:
    """The map expansion file of ``location`` (1.3 layout first, then the older one)."""
    for p in (root / "maps" / "expansion" / f"{location}.json", root / "maps" / f"{location}.json"):
        if p.is_file():
            return p
    raise FileNotFoundError(
        f"{root / 'maps' / 'expansion' / (location + '.json')}: missing; download the nuScenes "
        f"map expansion and extract it into {root / 'maps'}"
    )


def load_map_layers(path: Path) -> dict[str, list[Polygon]]:
    """Polygons (global x, y in metres) of each of ``MAP_LAYERS`` in a map expansion file,
    in the file's order; invalid polygons are left out, as PON leaves them out."""
    try:
        m = json.loads(path.read_text())
        nodes = {n["token"]: (n["x"], n["y"]) for n in m["node"]}
        polys = {p["token"]: p for p in m["polygon"]}
        out = {}
        for layer in MAP_LAYERS:
            out[layer] = []
            for record in m.get(layer, []):
                tokens = record.get("polygon_tokens") or [record["polygon_token"]]
                for t in tokens:
                    p = polys[t]
                    holes = [[nodes[n] for n in h["node_tokens"]] for h in p.get("holes", [])]
                    shell = [nodes[n] for n in p["exterior_node_tokens"]]
                    poly = Polygon(shell, [h for h in holes if h])
                    if poly.is_valid:
                        out[layer].append(poly)
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(
            f"{path}: not a readable nuScenes map expansion ({type(e).__name__}: {e})"
        ) from None
    return out


@dataclass
class LabelJob:
    """Everything one keyframe's labels need (picklable, for worker processes)."""

    token: str  # CAM_FRONT sample_data token = the PNG's name
    location: str
    T_global_cam: np.ndarray  # (4, 4) float64
    fx: float
    cx: float
    width: int
    boxes: list[
        tuple[str | None, np.ndarray]
    ]  # (PON class or None: invalid, (4, 3) global bottom corners)
    lidar: Path
    T_global_lidar: np.ndarray  # (4, 4) float64, at the LiDAR keyframe's own ego pose


def bottom_corners(ann: dict) -> np.ndarray:
    """(4, 3) global corners of a sample_annotation's bottom face (size = w, l, h), in the
    devkit's order (``Box.bottom_corners``: front right, front left, rear left, rear right)."""
    width, length, h = ann["size"]
    x, y = length, width
    local = np.array([[x, -y, -h], [x, y, -h], [-x, y, -h], [-x, -y, -h]], dtype=np.float64) / 2
    T = record_pose(ann).numpy()
    return local @ T[:3, :3].T + T[:3, 3]


def label_jobs(root: Path, version: str) -> list[LabelJob]:
    """One job per CAM_FRONT keyframe of a nuScenes version."""
    t = {n: read_table(root, version, n) for n in (
        "sensor", "calibrated_sensor", "ego_pose", "sample_data", "sample", "scene", "log",
        "sample_annotation", "instance", "category",
    )}  # fmt: skip
    channel = {s["token"]: s["channel"] for s in t["sensor"]}
    calib = {c["token"]: c for c in t["calibrated_sensor"]}
    ego = {e["token"]: e for e in t["ego_pose"]}
    location = {
        s["token"]: log["location"]
        for s in t["scene"]
        for log in t["log"]
        if log["token"] == s["log_token"]
    }
    scene_of = {s["token"]: s["scene_token"] for s in t["sample"]}
    category = {c["token"]: c["name"] for c in t["category"]}
    cat_of = {i["token"]: category[i["category_token"]] for i in t["instance"]}
    anns: dict[str, list[dict]] = {}
    for a in t["sample_annotation"]:
        anns.setdefault(a["sample_token"], []).append(a)
    key = {}  # (sample, channel) -> keyframe sample_data
    for sd in t["sample_data"]:
        if sd["is_key_frame"]:
            key[
                (sd["sample_token"], channel[calib[sd["calibrated_sensor_token"]]["sensor_token"]])
            ] = sd
    jobs = []
    for (sample, ch), sd in sorted(key.items(), key=lambda kv: kv[1]["timestamp"]):
        if ch != "CAM_FRONT":
            continue
        lidar = key.get((sample, "LIDAR_TOP"))
        if lidar is None:
            raise ValueError(
                f"{root / version / 'sample_data.json'}: sample {sample} has no LIDAR_TOP keyframe"
            )
        c = calib[sd["calibrated_sensor_token"]]
        T_global_cam = (record_pose(ego[sd["ego_pose_token"]]) @ record_pose(c)).numpy()
        T_global_lidar = (
            record_pose(ego[lidar["ego_pose_token"]])
            @ record_pose(calib[lidar["calibrated_sensor_token"]])
        ).numpy()
        K = c["camera_intrinsic"]
        boxes = [
            (DETECTION.get(cat_of[a["instance_token"]]), bottom_corners(a))
            for a in anns.get(sample, [])
        ]
        jobs.append(LabelJob(
            sd["token"], location[scene_of[sample]], T_global_cam, float(K[0][0]),
            float(K[0][2]), int(sd["width"]), boxes, root / lidar["filename"], T_global_lidar,
        ))  # fmt: skip
    return jobs


def plane_affine(T_global_cam: np.ndarray) -> np.ndarray:
    """(3, 3) affine: camera (x, z, 1) -> global (x, y, 1), the camera's y dropped (PON's)."""
    return T_global_cam[[0, 1, 3]][:, [0, 2, 3]]


def _shapely_affine(A: np.ndarray, geom):
    a, b, tx, c, d, ty = A.flatten()[:6]
    return affinity.affine_transform(geom, [a, b, c, d, tx, ty])


def fill_polygon(mask: np.ndarray, xz: np.ndarray, value: int, fill: str) -> None:
    """Fill the polygon of camera (x, z) vertices (N, 2) into ``mask`` (Hb, Wb) uint8:
    vertices rounded to PON's cell points, then OpenCV's ``fill``."""
    if len(xz) == 0:
        return
    pts = np.ascontiguousarray((np.asarray(xz) - (_X1, _Z1)) / PON_RESOLUTION)
    pts = pts.round().astype(np.int32)
    if fill == "convex":
        cv2.fillConvexPoly(mask, pts, value)
    else:
        cv2.fillPoly(mask, [pts], value)


def fill_geometry(mask: np.ndarray, geom, fill: str) -> None:
    """A polygon's exterior filled and its holes cleared; collections part by part (lines
    and points, from an intersection that only touches the view, cover no cell)."""
    if geom.geom_type == "Polygon":
        fill_polygon(mask, np.asarray(geom.exterior.coords), 1, fill)
        for hole in geom.interiors:
            fill_polygon(mask, np.asarray(hole.coords), 0, fill)
    elif hasattr(geom, "geoms"):
        for part in geom.geoms:
            fill_geometry(mask, part, fill)


def visible(fx: float, cx: float, width: int) -> np.ndarray:
    """(Hb, Wb) bool: the cell's point is inside the image's columns."""
    x, z = np.arange(_X1, _X2, PON_RESOLUTION), np.arange(_Z1, _Z2, PON_RESOLUTION)
    u = x / z[:, None] * fx + cx
    return (u >= 0) & (u < width)


def occluded(points_cam: np.ndarray) -> np.ndarray:
    """(Hb, Wb) bool: no LiDAR point (N, 3 camera frame) on the cell's ray at or beyond
    the cell's depth; rays are bins of the rounded x / z in steps of resolution / z2."""
    ray_width = PON_RESOLUTION / _Z2
    offset = _X1 / ray_width
    rays = int((_X2 - _X1) / ray_width)
    with np.errstate(divide="ignore", invalid="ignore"):  # points at z <= 0 are dropped
        ray = np.round(points_cam[:, 0] / points_cam[:, 2] / ray_width - offset)
    depth = points_cam[:, 2]
    keep = (ray > 0) & (ray < rays) & (depth > 0)
    far = np.zeros(rays)
    np.maximum.at(far, ray[keep].astype(np.int32), depth[keep])
    x, z = np.arange(_X1, _X2, PON_RESOLUTION), np.arange(_Z1, _Z2, PON_RESOLUTION)[:, None]
    cell_ray = np.round(x / z / ray_width - offset).astype(np.int32)
    return far[cell_ray] < z


def make_labels(job: LabelJob, layers: dict, fill: str = "convex") -> np.ndarray:
    """The PON-encoded (Hb, Wb) uint16 labels of one keyframe on ``PON_GRID`` (``layers``:
    STRtree and polygons of each map layer of the job's location)."""
    if fill not in FILLS:
        raise ValueError(f"fill: expected one of {FILLS}, got '{fill}'")
    A = plane_affine(job.T_global_cam)
    to_cam = np.linalg.inv(A)
    view = _shapely_affine(A, box(*PON_EXTENTS))  # the grid's area in global x, y
    masks = np.zeros((len(PON_CLASSES) + 1, *PON_GRID.shape), dtype=np.uint8)  # + invalid
    for bit, layer in enumerate(MAP_LAYERS):
        tree, polys = layers[layer]
        for i in sorted(tree.query(view).tolist()):
            fill_geometry(masks[bit], _shapely_affine(to_cam, polys[i].intersection(view)), fill)
    for name, corners in job.boxes:
        xz = corners[:, :2] @ to_cam[:2, :2].T + to_cam[:2, 2]
        fill_polygon(masks[PON_CLASSES.index(name) if name else -1], xz, 1, fill)
    labels = masks.astype(bool)
    invalid = labels[-1] | ~visible(job.fx, job.cx, job.width)
    cam = apply(np.linalg.inv(job.T_global_cam), apply(job.T_global_lidar, read_lidar(job.lidar)))
    invalid |= occluded(cam)
    return encode_multilabel(torch.from_numpy(labels[:-1]), torch.from_numpy(~invalid))


def map_layers(root: Path, location: str) -> dict[str, tuple[shapely.STRtree, list]]:
    """STRtree and polygons of each map layer of ``location``."""
    polys = load_map_layers(map_path(root, location))
    return {k: (shapely.STRtree(v), v) for k, v in polys.items()}
