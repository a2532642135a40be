"""CARLA sensor encodings and frames (docs/formats.md, "CARLA sensors").

Conventions: CARLA's world and actor frames are left-handed, x forward, y right, z up
(metres); ``Rotation(pitch, yaw, roll)`` in degrees with pitch > 0 nose up, yaw > 0
turning right (towards +y), roll > 0 lifting the left side. bevlab's frames are
right-handed (x forward, y left, z up): a CARLA point (x, y, z) is (x, -y, z) here, a
CARLA rotation R is F R F with F = diag(1, -1, 1), so pitch and roll keep their values and
yaw changes sign (``bevlab.geometry.rig``: yaw > 0 turns left). The camera frame is
OpenCV's (x right, y down, z forward): a CARLA camera actor looks along its x axis.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from bevlab.geometry.pose import from_euler, make_pose
from bevlab.geometry.rig import R_LEVEL

DEPTH_FAR = 1000.0  # metres of the all-ones depth code (the far plane: sky)

# semantic tags in the red channel, by CARLA release
TAGS = {
    "new": (  # CARLA >= 0.9.14
        "unlabeled", "road", "sidewalk", "building", "wall", "fence", "pole", "traffic_light",
        "traffic_sign", "vegetation", "terrain", "sky", "pedestrian", "rider", "car", "truck",
        "bus", "train", "motorcycle", "bicycle", "static", "dynamic", "other", "water",
        "road_line", "ground", "bridge", "rail_track", "guard_rail",
    ),
    "old": (  # CARLA 0.9.10 - 0.9.13
        "unlabeled", "building", "fence", "other", "pedestrian", "pole", "road_line", "road",
        "sidewalk", "vegetation", "vehicles", "wall", "traffic_sign", "sky", "ground",
        "bridge", "rail_track", "guard_rail", "traffic_light", "static", "dynamic", "water",
        "terrain",
    ),
}  # fmt: skip

F = torch.diag(torch.tensor([1.0, -1.0, 1.0], dtype=torch.float64))


def decode_depth(rgb: np.ndarray) -> torch.Tensor:
    """(H, W, 3) uint8 CARLA depth image (R, G, B as stored in a PNG) -> (H, W) z-depth in
    metres, 0 where the code is the far plane (nothing hit)."""
    c = rgb.astype(np.float64)
    code = c[..., 0] + c[..., 1] * 256.0 + c[..., 2] * 65536.0
    depth = DEPTH_FAR * code / (256.0**3 - 1)
    return torch.from_numpy(np.where(code >= 256.0**3 - 1, 0.0, depth)).float()


def encode_depth(depth: torch.Tensor) -> np.ndarray:
    """(H, W) z-depth in metres (0: nothing hit) -> (H, W, 3) uint8 CARLA depth image."""
    d = depth.double().clamp(0.0, DEPTH_FAR)
    code = torch.where(
        depth > 0, (d / DEPTH_FAR * (256.0**3 - 1)).round(), torch.tensor(256.0**3 - 1)
    )
    code = code.long().numpy()
    return np.stack([code % 256, code // 256 % 256, code // 65536], -1).astype(np.uint8)


def rotation(pitch: float, yaw: float, roll: float) -> torch.Tensor:
    """CARLA Rotation (degrees) -> (3, 3) float64 rotation in bevlab's right-handed axes."""
    return from_euler(
        torch.tensor(math.radians(roll), dtype=torch.float64),
        torch.tensor(-math.radians(pitch), dtype=torch.float64),
        torch.tensor(-math.radians(yaw), dtype=torch.float64),
    )


def transform(t: dict) -> torch.Tensor:
    """A CARLA Transform ``{x, y, z, pitch, yaw, roll}`` (metres, degrees) -> (4, 4) float64
    pose in bevlab's right-handed axes (e.g. T_world_ego of the ego vehicle)."""
    R = rotation(t["pitch"], t["yaw"], t["roll"])
    return make_pose(R, F @ torch.tensor([t["x"], t["y"], t["z"]], dtype=torch.float64))


def camera_pose(t: dict) -> torch.Tensor:
    """A camera actor's CARLA Transform relative to its parent -> T_parent_cam (4, 4), float64,
    with the camera frame OpenCV's (its x axis is the optical axis)."""
    T = transform(t)
    T[:3, :3] = T[:3, :3] @ R_LEVEL.double()
    return T


def from_pose(T: torch.Tensor) -> dict:
    """Inverse of ``transform``: a (4, 4) pose in bevlab's axes -> CARLA ``{x, y, z, pitch,
    yaw, roll}``; pitch in (-90, 90) degrees."""
    R, t = T[:3, :3].double(), F @ T[:3, 3].double()
    pitch = -math.degrees(math.asin(max(-1.0, min(1.0, -R[2, 0].item()))))
    yaw = -math.degrees(math.atan2(R[1, 0].item(), R[0, 0].item()))
    roll = math.degrees(math.atan2(R[2, 1].item(), R[2, 2].item()))
    return {"x": t[0].item(), "y": t[1].item(), "z": t[2].item(), "pitch": pitch, "yaw": yaw,
            "roll": roll}  # fmt: skip


def from_camera_pose(T: torch.Tensor) -> dict:
    """Inverse of ``camera_pose``."""
    T = T.double().clone()
    T[:3, :3] = T[:3, :3] @ R_LEVEL.double().T
    return from_pose(T)
