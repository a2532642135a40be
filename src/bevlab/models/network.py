"""The common BEV network: image encoder -> view transformer -> BEV decoder -> head.

``BEVNetwork(image (B, 3, H, W) in [0, 1], K (B, 3, 3) in pixels of that image,
T_bev_cam (B, 4, 4)) -> BEV logits (B, num_classes, Hb, Wb)`` on ``grid``. Every part is
a Hydra config (``model.encoder``, ``model.view_transformer``, ``model.decoder``,
``model.head``); the last three are partials completed here with the grid and the
channel count of the part before them (each part exposes ``out_channels``). A view
transformer is called as ``vt(feats (B, C, Hf, Wf), K, T_bev_cam, (H, W))`` and may use
any of its inputs; the renderer and the losses only ever see the returned logits.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

from bevlab.geometry import BEVGrid


class BEVNetwork(nn.Module):
    def __init__(
        self,
        grid: BEVGrid,
        num_classes: int,
        encoder: nn.Module,
        view_transformer: Callable[..., nn.Module],
        decoder: Callable[..., nn.Module],
        head: Callable[..., nn.Module],
    ):
        super().__init__()
        self.grid = grid
        self.encoder = encoder
        self.view_transformer = view_transformer(grid=grid, in_channels=encoder.out_channels)
        self.decoder = decoder(in_channels=self.view_transformer.out_channels)
        self.head = head(in_channels=self.decoder.out_channels, num_classes=num_classes)

    def features(self, image: torch.Tensor, K: torch.Tensor, T_bev_cam: torch.Tensor):
        """The decoder's BEV features (B, decoder.out_channels, Hb, Wb), before the head
        (other heads, e.g. BEV flow, read them too)."""
        feats = self.encoder(image)
        return self.decoder(self.view_transformer(feats, K, T_bev_cam, tuple(image.shape[-2:])))

    def forward(self, image: torch.Tensor, K: torch.Tensor, T_bev_cam: torch.Tensor):
        return self.head(self.features(image, K, T_bev_cam))
