"""Semantic sampling of a BEV at 3D points (thesis Eq. 3.6-3.7)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from bevlab.geometry import BEVGrid


def bev_coordinates(
    points_bev: torch.Tensor, grid: BEVGrid, z_band: tuple[float, float] | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Where BEV-frame points (..., 3) (metres; (..., 2) without a band) fall on ``grid``:
    normalised coordinates (..., 2) (``grid_sample``, ``align_corners=False``) and valid
    (...): inside the grid extent (and the height band), finite."""
    uv = grid.metric_to_normalized(points_bev[..., :2])
    valid = (uv.abs() <= 1).all(-1)  # inside the grid; false for NaN / inf too
    if z_band is not None:
        valid &= (points_bev[..., 2] >= z_band[0]) & (points_bev[..., 2] <= z_band[1])
    return uv, valid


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
    uv, valid = bev_coordinates(points_bev, grid, z_band)
    uv = uv.masked_fill(~valid[..., None], -2.0)  # invalid points sample zeros
    out = F.grid_sample(
        bev, uv[:, None], mode="bilinear", padding_mode="zeros", align_corners=False
    )
    return out[:, :, 0], valid


def sample_bev_at(
    bev: torch.Tensor, uv: torch.Tensor, sample: torch.Tensor, chunks: int | None = None
) -> torch.Tensor:
    """Bilinearly sample each point on the BEV of its own sample, all in one call.

    Args:
        bev: (B, C, Hb, Wb) BEV maps.
        uv: (M, 2) normalised coordinates (``grid_sample``, ``align_corners=False``).
        sample: (M,) long, the sample (row of ``bev``) of each point.
        chunks: how many equal chunks the points are sampled in, as one batch (the CPU
            kernel runs a batch's elements in parallel); default: one per CPU thread
            (at least 4096 points a chunk), one on other devices.
    Returns:
        values (C, M): what ``sample_bev`` gives each point on ``bev[sample]``.

    The B maps are laid side by side in one (C, Hb, B * (Wb + 2)) atlas with a zero column
    on each side of every map, so a tap beyond a map's edge reads zero exactly as
    ``padding_mode="zeros"`` does on the map alone; the points' columns are moved into
    their map's tile. Rows need no gap: rows beyond the atlas are zero padding already.
    The atlas row is B times longer, so float32 coordinates place a point to about
    1e-7 x B (Wb + 2) atlas pixels (2e-5 px for B = 8, Wb = 64).
    """
    B, C, Hb, Wb = bev.shape
    M, tile = uv.shape[0], Wb + 2
    atlas = F.pad(bev, (1, 1)).permute(1, 2, 0, 3).reshape(1, C, Hb, B * tile)
    # column in atlas pixels (+ 0.5, as (u + 1) * Wb / 2 is in map pixels + 0.5)
    col = (uv[:, 0] + 1) * (Wb / 2) + 1 + sample.to(uv.dtype) * tile
    g = torch.stack([col * (2 / (B * tile)) - 1, uv[:, 1]], -1)
    # chunks of points (the last padded with points outside the atlas) on the same
    # (expanded) atlas
    if chunks is None:
        on_cpu = bev.device.type == "cpu"
        chunks = max(1, min(torch.get_num_threads(), M // 4096)) if on_cpu else 1
    pad = -M % chunks
    if pad:
        g = torch.cat([g, g.new_full((pad, 2), -2.0)])
    out = F.grid_sample(
        atlas.expand(chunks, -1, -1, -1),
        g.view(chunks, 1, -1, 2),
        mode="bilinear",
        padding_mode="zeros",
        align_corners=False,
    )
    out = out.view(chunks, C, -1).permute(1, 0, 2).reshape(C, M + pad)
    return out[:, :M] if pad else out
