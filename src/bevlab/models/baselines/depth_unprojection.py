"""Depth unprojection: every pixel unprojected with its depth, height dropped, class written."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from bevlab.geometry import BEVGrid, pixel_grid, points_to_bev, unproject_depth


class DepthUnprojection(nn.Module):
    """BEV logits (B, C, Hb, Wb): each valid pixel's class is written into the cell its
    point falls in (no filtering; collisions resolved by write order, i.e. not handled),
    on a grid ``coarse`` times coarser, upsampled by nearest neighbour. Logits are +-10."""

    def __init__(self, grid: BEVGrid, num_classes: int, multilabel: bool, coarse: int = 1):
        super().__init__()
        self.grid, self.C, self.multilabel, self.coarse = grid, num_classes, multilabel, coarse

    def forward(
        self,
        pv: torch.Tensor,
        pv_valid: torch.Tensor,
        depth: torch.Tensor,
        K: torch.Tensor,
        T_bev_cam: torch.Tensor,
    ) -> torch.Tensor:
        """pv (B, C, H, W) bool or (B, H, W) ids, pv_valid (B, H, W), depth (B, H, W) metres."""
        B, H, W = depth.shape
        coarse = BEVGrid(self.grid.x, self.grid.y, self.grid.resolution * self.coarse, self.grid.z)
        Hc, Wc = coarse.shape
        px = pixel_grid(H, W, device=depth.device).reshape(1, -1, 2).expand(B, -1, 2)
        pts = points_to_bev(unproject_depth(px, depth.reshape(B, -1), K[:, None]), T_bev_cam)
        rc, inside = coarse.metric_to_cell(pts[..., :2])
        ok = inside & pv_valid.reshape(B, -1) & (depth.reshape(B, -1) > 0)
        cell = rc[..., 0].clamp(0, Hc - 1) * Wc + rc[..., 1].clamp(0, Wc - 1)
        if self.multilabel:
            lab = pv.flatten(2).float()
        else:
            ids = pv.reshape(B, -1)
            ok &= ids < self.C
            lab = F.one_hot(ids.clamp(0, self.C - 1), self.C).movedim(-1, 1).float()
        out = torch.zeros(B, self.C, Hc * Wc, device=depth.device)
        hit = torch.zeros(B, Hc * Wc, device=depth.device)
        for b in range(B):
            sel = ok[b]
            out[b][:, cell[b, sel]] = lab[b][:, sel]  # last write wins (no collision handling)
            hit[b, cell[b, sel]] = 1.0
        out = out.reshape(B, self.C, Hc, Wc) * hit.reshape(B, 1, Hc, Wc)
        if self.coarse > 1:
            out = F.interpolate(out, size=self.grid.shape, mode="nearest")
        return out * 20 - 10
