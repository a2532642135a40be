"""PON's nuScenes BEV labels made from the map expansion, the annotated boxes and the
keyframe's LiDAR (formats.md, "PON nuScenes BEV labels"), one 16-bit PNG per CAM_FRONT
keyframe: ``python -m bevlab.data.prepare nuscenes_labels``.

Conventions: the grid is PON's, in the camera frame (x lateral right, z forward):
``PON_GRID`` is bevlab's view of it (BEV x = camera z 1..50 m, BEV y = -camera x 25 m left
.. 25 m right, 0.25 m cells, row 0 nearest). A cell holds a class when its centre lies
inside the class' footprint, projected onto the camera's x-z plane:

- bits 0-3: map-expansion polygons of ``MAP_LAYERS`` (global x-y at the ground, z = 0);
- bits 4-13: the bottom faces of the keyframe's boxes of the 10 detection classes;
- bit 14 (invalid): outside the camera's horizontal field of view (u = x / z fx + cx not
  in [0, width)); occluded: no LiDAR return of the keyframe's LIDAR_TOP on the cell's ray
  (rays binned by x / z in steps of resolution / far, as PON) at or beyond the cell's
  depth; under the boxes of categories outside the 10 classes (animals, debris, ...).

Map expansion files are read as JSON (``maps/expansion/<location>.json`` from 1.3 on, or
``maps/<location>.json`` before), with ``polygon_token`` or ``polygon_tokens`` on any
layer, so that files the devkit refuses (< 1.3) are read too; geometry by shapely 2.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
import torch
from shapely.geometry import Polygon

from bevlab.data.encodings import encode_multilabel
from bevlab.data.nuscenes import PON_CLASSES, read_table
from bevlab.geometry import BEVGrid, from_quaternion

PON_GRID = BEVGrid(x=(1.0, 50.0), y=(25.0, -25.0), resolution=0.25, z=(-4.0, 2.0))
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
    """Polygons (global x, y in metres) of each of ``MAP_LAYERS`` in a map expansion file."""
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
                    out[layer].append(shapely.make_valid(Polygon(shell, [h for h in holes if h])))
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
    T_cam_global: np.ndarray  # (4, 4)
    fx: float
    cx: float
    width: int
    boxes: list[
        tuple[str | None, np.ndarray]
    ]  # (PON class or None: invalid, (4, 3) global bottom corners)
    lidar: Path
    T_cam_lidar: np.ndarray  # (4, 4)


def _pose(record: dict) -> np.ndarray:
    """T (4, 4) float64 of a record's rotation (w, x, y, z) and translation (global metres:
    float64, as they are km from the map origin)."""
    q, t = (torch.tensor(record[k], dtype=torch.float64) for k in ("rotation", "translation"))
    return from_quaternion(q, t).numpy()


def bottom_corners(ann: dict) -> np.ndarray:
    """(4, 3) global corners of a sample_annotation's bottom face (size = w, l, h)."""
    width, length, h = ann["size"]
    x, y = length, width
    local = np.array([[x, y, -h], [x, -y, -h], [-x, -y, -h], [-x, y, -h]], dtype=np.float64) / 2
    T = _pose(ann)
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
        T_global_cam = _pose(ego[sd["ego_pose_token"]]) @ _pose(c)
        T_global_lidar = _pose(ego[lidar["ego_pose_token"]]) @ _pose(
            calib[lidar["calibrated_sensor_token"]]
        )
        T_cam_global = np.linalg.inv(T_global_cam)
        K = c["camera_intrinsic"]
        boxes = [
            (DETECTION.get(cat_of[a["instance_token"]]), bottom_corners(a))
            for a in anns.get(sample, [])
        ]
        jobs.append(LabelJob(
            sd["token"], location[scene_of[sample]], T_cam_global, float(K[0][0]), float(K[0][2]),
            int(sd["width"]), boxes, root / lidar["filename"], T_cam_global @ T_global_lidar,
        ))  # fmt: skip
    return jobs


def _camera_plane(T_cam_global: np.ndarray, geom):
    """A global geometry (x, y at z = 0) as camera-frame (x, z) coordinates."""

    def to_cam(xy: np.ndarray) -> np.ndarray:
        p = xy @ T_cam_global[:3, :2].T + T_cam_global[:3, 3]
        return p[:, [0, 2]]

    return shapely.transform(geom, to_cam)


def read_lidar(path: Path) -> np.ndarray:
    """(N, 3) points of a nuScenes ``.pcd.bin`` (float32 x 5: x, y, z, intensity, ring)."""
    try:
        raw = np.fromfile(path, dtype=np.float32)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: file is missing") from None
    if raw.size % 5:
        raise ValueError(
            f"{path}: {raw.size} floats, not a multiple of 5 (x, y, z, intensity, ring)"
        )
    return raw.reshape(-1, 5)[:, :3].astype(np.float64)


def occluded(points_cam: np.ndarray, x: np.ndarray, z: np.ndarray, grid: BEVGrid) -> np.ndarray:
    """(Hb, Wb) bool: no LiDAR point (N, 3 camera frame) on the cell's ray at or beyond
    the cell's depth; cell centres at camera (x, z) (Hb, Wb). Rays are bins of x / z of
    width resolution / far (PON's)."""
    width = grid.resolution / grid.x[1]
    p = points_cam[points_cam[:, 2] > 0.1]
    ray = np.floor(p[:, 0] / p[:, 2] / width).astype(np.int64)
    cell_ray = np.floor(x / z / width).astype(np.int64)
    lo = min(ray.min(initial=0), cell_ray.min())
    far = np.zeros(max(ray.max(initial=0), cell_ray.max()) - lo + 1)
    np.maximum.at(far, ray - lo, p[:, 2])
    return far[cell_ray - lo] < z


def make_labels(job: LabelJob, layers: dict, grid: BEVGrid = PON_GRID) -> np.ndarray:
    """The PON-encoded (Hb, Wb) uint16 labels of one keyframe (``layers``: STRtree and
    polygons of each map layer of the job's location)."""
    c = grid.cell_centres(dtype=torch.float64).numpy()
    z, x = c[..., 0], -c[..., 1]  # camera frame: z forward, x right
    C = len(PON_CLASSES)
    labels = np.zeros((C, *grid.shape), dtype=bool)
    corners = np.array([[x.min(), 0, z.min()], [x.max(), 0, z.min()], [x.max(), 0, z.max()],
                        [x.min(), 0, z.max()]])  # fmt: skip
    T_global_cam = np.linalg.inv(job.T_cam_global)
    ground = corners @ T_global_cam[:3, :3].T + T_global_cam[:3, 3]
    region = shapely.convex_hull(shapely.multipoints(ground[:, :2])).buffer(5.0)  # global x, y
    for bit, layer in enumerate(MAP_LAYERS):
        tree, polys = layers[layer]
        hits = [polys[i] for i in tree.query(region)]
        if hits:
            labels[bit] = shapely.contains_xy(
                _camera_plane(job.T_cam_global, shapely.union_all(hits)), x, z
            )
    invalid = np.zeros(grid.shape, dtype=bool)
    for name, corners in job.boxes:
        cam = corners @ job.T_cam_global[:3, :3].T + job.T_cam_global[:3, 3]
        inside = shapely.contains_xy(shapely.convex_hull(shapely.multipoints(cam[:, [0, 2]])), x, z)
        if name is None:
            invalid |= inside
        else:
            labels[PON_CLASSES.index(name)] |= inside
    u = x / z * job.fx + job.cx
    invalid |= (u < 0) | (u >= job.width)
    pts = read_lidar(job.lidar)
    invalid |= occluded(pts @ job.T_cam_lidar[:3, :3].T + job.T_cam_lidar[:3, 3], x, z, grid)
    return encode_multilabel(torch.from_numpy(labels), torch.from_numpy(~invalid))


def map_layers(root: Path, location: str) -> dict[str, tuple[shapely.STRtree, list]]:
    """STRtree and polygons of each map layer of ``location``."""
    polys = load_map_layers(map_path(root, location))
    return {k: (shapely.STRtree(v), v) for k, v in polys.items()}
