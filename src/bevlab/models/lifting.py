"""Lifting frames and the parameter-free voxel lifting of Simple-BEV.

Conventions: voxel centres are fixed metric points of the BEV grid (BEV frame, x forward,
y left, z up, metres) at ``z_bins`` heights spanning ``grid.z``. ``frame`` chooses where
the voxel grid lives:
    * ``gravity``: in the BEV frame through the given T_bev_cam (a known pitch and roll
      of the camera are compensated, the collapsed plane stays parallel to the ground);
    * ``camera``: aligned with the camera as in the original models: the camera is taken
      as level at its mounting position (only T_bev_cam's translation is used).
Image coordinates are normalised for ``grid_sample(align_corners=False)`` from pixel
centres: u_n = (2u + 1) / W_img - 1 (not Simple-BEV's align-corners formula, which is up
to half a feature pixel off at the image edges).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from bevlab.geometry import BEVGrid, normalise_pixels
from bevlab.geometry.rig import R_LEVEL

FRAMES = ("gravity", "camera")


def check_frame(frame: str) -> str:
    if frame not in FRAMES:
        raise ValueError(f"model.view_transformer.frame: expected one of {FRAMES}, got '{frame}'")
    return frame


def lifting_pose(T_bev_cam: torch.Tensor, frame: str) -> torch.Tensor:
    """T_bev_cam (B, 4, 4) -> the pose (B, 4, 4) the lifting assumes in ``frame``."""
    if frame == "gravity":
        return T_bev_cam
    T = T_bev_cam.clone()
    T[:, :3, :3] = R_LEVEL.to(T)
    return T


def voxel_centres(grid: BEVGrid, z_bins: int) -> torch.Tensor:
    """(Z, Hb, Wb, 3) voxel centres in the BEV frame, heights from grid.z[0] up."""
    Hb, Wb = grid.shape
    z0, z1 = grid.z
    zs = z0 + (torch.arange(z_bins) + 0.5) * (z1 - z0) / z_bins
    xy = grid.cell_centres()[None].expand(z_bins, Hb, Wb, 2)
    return torch.cat([xy, zs[:, None, None, None].expand(z_bins, Hb, Wb, 1)], -1)


def project_points(
    points: torch.Tensor, K: torch.Tensor, T: torch.Tensor, image_hw: tuple[int, int]
) -> tuple[torch.Tensor, torch.Tensor]:
    """BEV-frame points (P, 3) into cameras (K (B, 3, 3), T_bev_cam (B, 4, 4)) of an image
    (H, W) -> normalised ``grid_sample`` coordinates (B, P, 2) and z-depth (B, P) in metres.
    Points less than 0.1 m in front of the camera get coordinates -2 (sampled as zero)."""
    H, W = image_hw
    R, t = T[:, :3, :3], T[:, :3, 3]
    cam = (points[None] - t[:, None]) @ R  # (B, P, 3) = R^T (x - t)
    z = cam[..., 2]
    uv = cam[..., :2] / z.clamp(min=1e-3)[..., None] @ K[:, :2, :2].transpose(1, 2)
    uv = uv + K[:, None, :2, 2]
    norm = normalise_pixels(uv, H, W)
    return torch.where((z > 0.1)[..., None], norm, torch.full_like(norm, -2.0)), z


class VoxelLifting(nn.Module):
    """Simple-BEV's lifting: features (B, C, Hf, Wf) of an image (H, W) sampled bilinearly at
    the projected voxel centres -> (B, C * Z, Hb, Wb), channel index c * Z + z.

    One 4-D ``grid_sample`` over all voxels; the output is a view of its result."""

    def __init__(self, grid: BEVGrid, in_channels: int, z_bins: int = 8, frame: str = "gravity"):
        super().__init__()
        self.grid, self.z_bins, self.frame = grid, z_bins, check_frame(frame)
        self.out_channels = in_channels * z_bins
        self.register_buffer("voxels", voxel_centres(grid, z_bins).reshape(-1, 3), persistent=False)

    def forward(self, feats, K, T_bev_cam, image_hw):
        B, C = feats.shape[:2]
        Hb, Wb = self.grid.shape
        coords, _ = project_points(self.voxels, K, lifting_pose(T_bev_cam, self.frame), image_hw)
        out = F.grid_sample(feats, coords.view(B, self.z_bins * Hb, Wb, 2), align_corners=False)
        return out.view(B, C * self.z_bins, Hb, Wb)


def depth_range_of(grid: BEVGrid, depth_range=None) -> tuple[float, float]:
    """(near, far) z-depth in metres of learned depth bins; default from the grid: half
    its near edge (at least 0.5 m) to the distance of its far corners."""
    if depth_range is not None:
        near, far = (float(d) for d in depth_range)
        if not 0 < near < far:
            raise ValueError(
                f"model.view_transformer.depth_range: expected 0 < near < far, got {depth_range}"
            )
        return near, far
    half_width = max(abs(grid.y[0]), abs(grid.y[1]))
    return max(0.5, grid.x[0] / 2), float((grid.x[1] ** 2 + half_width**2) ** 0.5)
