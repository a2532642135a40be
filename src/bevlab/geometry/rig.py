"""Camera rigs: intrinsics and mounting of one monocular camera on a vehicle.

Mounting angles (degrees in configs, radians inside) relate the camera to the BEV
(vehicle) frame (x forward, y left, z up):
    * yaw > 0 turns the camera to the left (about +z);
    * pitch > 0 tilts the optical axis up (nose up, as CARLA's pitch);
    * roll > 0 rotates the camera about its forward axis so that its left side goes up.
R_bev_cam = Rz(yaw) @ Ry(-pitch) @ Rx(roll) @ R_level, where R_level maps a level
OpenCV camera to the BEV axes (z_cam -> x, x_cam -> -y, y_cam -> -z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import torch

from bevlab.geometry.camera import intrinsics_from_hfov
from bevlab.geometry.pose import from_euler, make_pose

R_LEVEL = torch.tensor([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def t_bev_cam_from_mount(
    height: float,
    roll_deg: float = 0.0,
    pitch_deg: float = 0.0,
    yaw_deg: float = 0.0,
    x: float = 0.0,
    y: float = 0.0,
    dtype=torch.float32,
) -> torch.Tensor:
    """T_bev_cam (4, 4) of a camera at (x, y, height) metres in the BEV frame with the given angles."""
    if height <= 0:
        raise ValueError(f"camera mounting height must be > 0 m, got {height}")
    a = torch.tensor(
        [math.radians(roll_deg), -math.radians(pitch_deg), math.radians(yaw_deg)],
        dtype=torch.float64,
    )
    R = from_euler(a[0], a[1], a[2]) @ R_LEVEL.double()
    return make_pose(R, torch.tensor([x, y, height], dtype=torch.float64)).to(dtype)


@dataclass(frozen=True)
class CameraMount:
    """Where the camera sits on the vehicle: metres and degrees (see module docstring)."""

    height: float = 1.5
    x: float = 0.0
    y: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0

    def T_bev_cam(self, dtype=torch.float32) -> torch.Tensor:
        """T_bev_cam (4, 4) of this mounting."""
        return t_bev_cam_from_mount(
            self.height, self.roll, self.pitch, self.yaw, self.x, self.y, dtype
        )


@dataclass(frozen=True)
class CameraRig:
    """One pinhole camera: image size (pixels), horizontal FoV (degrees) and mounting."""

    name: str = "default"
    width: int = 192
    height: int = 96
    hfov: float = 70.0
    mount: CameraMount = field(default_factory=CameraMount)

    def __post_init__(self) -> None:
        if isinstance(self.mount, dict):  # built from a plain config mapping
            object.__setattr__(self, "mount", CameraMount(**self.mount))
        if self.width <= 0 or self.height <= 0:
            raise ValueError(
                f"rig '{self.name}': image size must be positive, got {self.width}x{self.height}"
            )
        if not 0 < self.hfov < 180:
            raise ValueError(
                f"rig '{self.name}': hfov must be in (0, 180) degrees, got {self.hfov}"
            )

    def K(self, dtype=torch.float32) -> torch.Tensor:
        """Intrinsics (3, 3) in pixels."""
        return intrinsics_from_hfov(self.hfov, self.width, self.height, dtype)

    def T_bev_cam(self, dtype=torch.float32) -> torch.Tensor:
        """T_bev_cam (4, 4) of the mounting."""
        return self.mount.T_bev_cam(dtype)

    def with_size(self, width: int, height: int) -> CameraRig:
        """The same camera rendering at another resolution (same HFOV)."""
        return replace(self, width=width, height=height)
