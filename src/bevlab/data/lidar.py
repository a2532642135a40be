"""nuScenes LIDAR_TOP point clouds, and the sparse z-depth of a camera frame made from them:
the depth source ``python -m bevlab.data.prepare depth --source lidar`` (no network).

Each CAM_FRONT sample_data frame (keyframes and sweeps) takes the LIDAR_TOP sample_data of
its scene nearest in time (LIDAR_TOP runs at 20 Hz, the camera at 12 Hz: at most 25 ms
apart); its points go to the global frame at the LiDAR's own ego pose, then into the
camera at the camera's ego pose (both float64), and are projected with K at the native
image size. A pixel holds the z-depth of the nearest point that lands in it (pixel centres
at integer coordinates: the pixel of u is round(u)); points nearer than ``MIN_DEPTH``
(the devkit's ``map_pointcloud_to_image`` default: the ego's own body) are dropped; 0 is
no depth. About 2 % of CAM_FRONT pixels get a point from the 32-beam LiDAR.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bevlab.data.nuscenes import read_table, record_pose

MIN_DEPTH = 1.0  # m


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


def apply(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (N, 3) moved by T (4, 4)."""
    return points @ T[:3, :3].T + T[:3, 3]


@dataclass
class LidarFrame:
    """A camera frame and the LiDAR sweep its depth is made from."""

    key: str  # the camera's sample_data token
    size: tuple[int, int]  # native (W, H)
    K: np.ndarray  # (3, 3) at the native size
    T_global_cam: np.ndarray  # (4, 4) float64
    lidar: Path
    T_global_lidar: np.ndarray  # (4, 4) float64
    dt: float  # seconds between the sweep and the image


def lidar_frames(root: Path, version: str, channel: str = "CAM_FRONT") -> list[LidarFrame]:
    """Every ``channel`` sample_data frame with its scene's LIDAR_TOP sweep nearest in time."""
    t = {n: read_table(root, version, n) for n in (
        "sensor", "calibrated_sensor", "ego_pose", "sample_data", "sample",
    )}  # fmt: skip
    sensor = {s["token"]: s["channel"] for s in t["sensor"]}
    calib = {c["token"]: c for c in t["calibrated_sensor"]}
    ego = {e["token"]: e for e in t["ego_pose"]}
    scene_of = {s["token"]: s["scene_token"] for s in t["sample"]}

    def channel_of(sd: dict) -> str:
        return sensor[calib[sd["calibrated_sensor_token"]]["sensor_token"]]

    def to_global(sd: dict) -> np.ndarray:
        return (
            record_pose(ego[sd["ego_pose_token"]])
            @ record_pose(calib[sd["calibrated_sensor_token"]])
        ).numpy()

    sweeps: dict[str, list[dict]] = {}
    for sd in t["sample_data"]:
        if channel_of(sd) == "LIDAR_TOP":
            sweeps.setdefault(scene_of[sd["sample_token"]], []).append(sd)
    for s in sweeps.values():
        s.sort(key=lambda sd: sd["timestamp"])
    out = []
    for sd in t["sample_data"]:
        if channel_of(sd) != channel:
            continue
        scene = sweeps.get(scene_of[sd["sample_token"]])
        if not scene:
            raise ValueError(
                f"{root / version / 'sample_data.json'}: the scene of {channel} frame "
                f"{sd['token']} has no LIDAR_TOP sample_data"
            )
        stamps = [s["timestamp"] for s in scene]
        i = bisect.bisect_left(stamps, sd["timestamp"])
        near = min(
            (j for j in (i - 1, i) if 0 <= j < len(scene)),
            key=lambda j: abs(stamps[j] - sd["timestamp"]),
        )
        lidar = scene[near]
        out.append(LidarFrame(
            sd["token"], (int(sd["width"]), int(sd["height"])),
            np.array(calib[sd["calibrated_sensor_token"]]["camera_intrinsic"], dtype=np.float64),
            to_global(sd), root / lidar["filename"], to_global(lidar),
            abs(lidar["timestamp"] - sd["timestamp"]) / 1e6,
        ))  # fmt: skip
    return out


def sparse_depth(points_cam: np.ndarray, K: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W) float32 z-depth of camera-frame points (N, 3): per pixel the nearest point
    at least ``MIN_DEPTH`` in front of the camera; 0 = none."""
    W, H = size
    p = points_cam[points_cam[:, 2] >= MIN_DEPTH]
    u = np.round(p[:, 0] / p[:, 2] * K[0, 0] + K[0, 2]).astype(np.int64)
    v = np.round(p[:, 1] / p[:, 2] * K[1, 1] + K[1, 2]).astype(np.int64)
    inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
    flat, z = v[inside] * W + u[inside], p[inside, 2]
    depth = np.full(H * W, np.inf)
    np.minimum.at(depth, flat, z)
    depth[~np.isfinite(depth)] = 0.0
    return depth.reshape(H, W).astype(np.float32)


def frame_depth(f: LidarFrame) -> np.ndarray:
    """The sparse z-depth (H, W) of one camera frame from its LiDAR sweep."""
    cam = apply(np.linalg.inv(f.T_global_cam), apply(f.T_global_lidar, read_lidar(f.lidar)))
    return sparse_depth(cam, f.K, f.size)
