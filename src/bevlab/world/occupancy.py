"""The world's exact occupancy on the voxels of a BEV grid (a density source for the
volumetric renderer: what a perfect density field would predict).

Voxels: the grid's cells (Hb, Wb) times ``Z = (z_high - z_low) / resolution`` height bins
of the grid's z band, in the frame's BEV frame (nominal mounting, true body pose, as the
BEV truth). A voxel is occupied when its centre lies below the ground or inside a solid
(box or sphere) at time t.
"""

from __future__ import annotations

import torch

from bevlab.geometry import BEVGrid
from bevlab.world.town import Town

MAX_Z_BINS = 16  # stored as the bits of a uint16 PNG


def z_bins(grid: BEVGrid) -> int:
    n = round((grid.z[1] - grid.z[0]) / grid.resolution)
    if not 1 <= n <= MAX_Z_BINS:
        raise ValueError(
            f"occupancy: the grid's z band {grid.z} at {grid.resolution} m gives {n} height bins; "
            f"expected 1..{MAX_Z_BINS}"
        )
    return n


def voxel_centres(grid: BEVGrid) -> torch.Tensor:
    """(Z, Hb, Wb, 3) voxel centres in the BEV frame (metres)."""
    Z = z_bins(grid)
    xy = grid.cell_centres()
    z = grid.z[0] + (torch.arange(Z, dtype=torch.float32) + 0.5) * grid.resolution
    Hb, Wb = grid.shape
    return torch.cat([xy.expand(Z, Hb, Wb, 2), z[:, None, None, None].expand(Z, Hb, Wb, 1)], dim=-1)


def occupancy_grid(
    town: Town, t: float, T_world_bev: torch.Tensor, grid: BEVGrid, chunk: int = 64
) -> torch.Tensor:
    """(Z, Hb, Wb) bool: voxels of ``grid`` (in the BEV frame at ``T_world_bev``) that
    are below the ground or inside a solid at time ``t``."""
    c = voxel_centres(grid)
    shape = c.shape[:3]
    p = c.reshape(-1, 3) @ T_world_bev[:3, :3].T + T_world_bev[:3, 3]
    occ = p[:, 2] <= town.ground_height(p[:, :2])
    boxes = town.solids_at(t)[0]
    for lo in range(0, len(boxes), chunk):
        b = boxes[lo : lo + chunk]
        cos, sin = torch.cos(b[:, 3]), torch.sin(b[:, 3])
        dx, dy = p[:, None, 0] - b[:, 0], p[:, None, 1] - b[:, 1]
        along, across = dx * cos + dy * sin, -dx * sin + dy * cos
        dz = p[:, None, 2] - b[:, 2]
        inside = (along.abs() <= b[:, 4] / 2) & (across.abs() <= b[:, 5] / 2)
        occ |= (inside & (dz >= 0) & (dz <= b[:, 6])).any(1)
    s = town.spheres
    for lo in range(0, len(s), chunk):
        q = s[lo : lo + chunk]
        occ |= ((p[:, None, :] - q[:, :3]).square().sum(-1) <= q[:, 3].square()).any(1)
    return occ.reshape(shape)
