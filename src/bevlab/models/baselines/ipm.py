"""Inverse perspective mapping of PV (pseudo)labels with the ground homography."""

from __future__ import annotations

import torch
from torch import nn

from bevlab.geometry import BEVGrid, apply_homography, ground_homography


class IPM(nn.Module):
    """BEV logits (B, C, Hb, Wb) = PV targets of the reference frame looked up (nearest) at
    the pixel where the flat-ground homography (nominal K, T_bev_cam) maps each cell
    centre. Cells that map outside the image get no class. Logits are +-10."""

    def __init__(self, grid: BEVGrid, num_classes: int, multilabel: bool):
        super().__init__()
        self.grid, self.C, self.multilabel = grid, num_classes, multilabel

    def forward(
        self, pv: torch.Tensor, pv_valid: torch.Tensor, K: torch.Tensor, T_bev_cam: torch.Tensor
    ):
        """pv: (B, C, H, W) bool (multilabel) or (B, H, W) ids; pv_valid (B, H, W)."""
        B = K.shape[0]
        H, W = pv_valid.shape[-2:]
        Hb, Wb = self.grid.shape
        cells = self.grid.cell_centres(device=K.device).reshape(1, -1, 2).expand(B, -1, 2)
        px, w = apply_homography(ground_homography(K, T_bev_cam), cells)
        u, v = px[..., 0].round().long(), px[..., 1].round().long()
        ok = (w > 0) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
        idx = v.clamp(0, H - 1) * W + u.clamp(0, W - 1)
        ok &= torch.gather(pv_valid.flatten(1), 1, idx)
        if self.multilabel:
            lab = torch.gather(pv.flatten(2), 2, idx[:, None].expand(B, self.C, -1)) & ok[:, None]
        else:
            ids = torch.gather(pv.flatten(1), 1, idx)
            ok &= ids < self.C
            lab = (
                torch.nn.functional.one_hot(ids.clamp(0, self.C - 1), self.C).movedim(-1, 1).bool()
                & ok[:, None]
            )
        return (lab.float() * 20 - 10).reshape(B, self.C, Hb, Wb)
