"""Parameter-free lifting: sample image features at projected voxel centres (Simple-BEV).

Voxel centres are fixed metric points of the BEV grid at ``Z`` heights. ``frame`` chooses
where the voxel grid lives:
    * ``gravity``: in the BEV frame through the given T_bev_cam (pitch and roll of the
      camera are compensated, the collapsed plane stays parallel to the ground);
    * ``camera``: aligned with the camera as in the original models: the camera is taken
      as level at its mounting height (only T_bev_cam's translation is used).
Sampling uses one 4-D ``grid_sample`` with ``align_corners=False`` and pixel-centre
normalisation u_n = (2u + 1) / W_img - 1, so the output is a view (B, C*Z, Hb, Wb).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from bevlab.geometry import BEVGrid
from bevlab.geometry.rig import R_LEVEL


class VoxelLifting(nn.Module):
    def __init__(self, grid: BEVGrid, z_bins: int = 8, frame: str = "gravity"):
        super().__init__()
        if frame not in ("gravity", "camera"):
            raise ValueError(f"model.lifting.frame: expected 'gravity' or 'camera', got '{frame}'")
        self.grid, self.z_bins, self.frame = grid, z_bins, frame
        Hb, Wb = grid.shape
        xy = grid.cell_centres()  # (Hb, Wb, 2)
        z0, z1 = grid.z
        zs = z0 + (torch.arange(z_bins) + 0.5) * (z1 - z0) / z_bins
        pts = torch.cat(
            [xy[None].expand(z_bins, Hb, Wb, 2), zs[:, None, None, None].expand(z_bins, Hb, Wb, 1)],
            -1,
        )
        self.register_buffer(
            "voxels", pts.reshape(-1, 3), persistent=False
        )  # (Z*Hb*Wb, 3) BEV frame

    def forward(
        self,
        feats: torch.Tensor,
        K: torch.Tensor,
        T_bev_cam: torch.Tensor,
        image_hw: tuple[int, int],
    ):
        """feats (B, C, Hf, Wf) of an image (H, W) with intrinsics K (B, 3, 3) -> (B, C*Z, Hb, Wb)."""
        B, C = feats.shape[:2]
        H, W = image_hw
        T = T_bev_cam
        if self.frame == "camera":
            T = T.clone()
            T[:, :3, :3] = R_LEVEL.to(T)
        R, t = T[:, :3, :3], T[:, :3, 3]
        cam = (self.voxels[None] - t[:, None]) @ R  # (B, P, 3) = R^T (x - t)
        z = cam[..., 2]
        uv = (
            cam[..., :2] / z.clamp(min=1e-3)[..., None] @ K[:, :2, :2].transpose(1, 2)
            + K[:, None, :2, 2]
        )
        norm = torch.stack([(2 * uv[..., 0] + 1) / W - 1, (2 * uv[..., 1] + 1) / H - 1], -1)
        norm = torch.where((z > 0.1)[..., None], norm, torch.full_like(norm, -2.0))
        Hb, Wb = self.grid.shape
        out = F.grid_sample(feats, norm.reshape(B, self.z_bins * Hb, Wb, 2), align_corners=False)
        return out.view(B, C * self.z_bins, Hb, Wb)
