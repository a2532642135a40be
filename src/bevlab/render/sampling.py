"""Semantic sampling of a BEV at 3D points (thesis Eq. 3.6-3.7)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from bevlab.geometry import BEVGrid


def sample_bev(
    bev: torch.Tensor,
    points_bev: torch.Tensor,
    grid: BEVGrid,
    z_band: tuple[float, float] | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Bilinearly sample BEV maps at BEV-frame points, dropping their height.

    Args:
        bev: (B, C, Hb, Wb) logits or probabilities on ``grid``.
        points_bev: (B, N, 3) points in the BEV frame (metres).
        z_band: optional (low, high) heights; points outside are invalid.
    Returns:
        values (B, C, N) and valid (B, N): inside the grid extent (and band), finite.
    """
    uv = grid.metric_to_normalized(points_bev[..., :2])
    valid = (uv.abs() <= 1).all(-1)  # inside the grid; false for NaN / inf too
    if z_band is not None:
        valid &= (points_bev[..., 2] >= z_band[0]) & (points_bev[..., 2] <= z_band[1])
    uv = uv.masked_fill(~valid[..., None], -2.0)  # invalid points sample zeros
    out = F.grid_sample(
        bev, uv[:, None], mode="bilinear", padding_mode="zeros", align_corners=False
    )
    return out[:, :, 0], valid
