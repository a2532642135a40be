"""A Behind-the-Scenes-style neural density field (thesis Section 3.3.3, BtS [71]).

Conventions: an image (B, 3, H, W) in [0, 1] with intrinsics K in its pixels; a point is
addressed by its ray (pixel (u, v), as ``grid_sample`` coordinates in [-1, 1] of that
image, ``normalise_pixels``) and its z-depth in metres in that camera. Because both are
normalised by the image, a resized image (with K scaled by the same function) asks the
same questions of the field. The field answers densities per metre (softplus).

``encode(image) -> feats (B, F, Hf, Wf)``: the encoder-decoder's pixel-aligned features.
``ray_features(feats, uv (B, N, 2)) -> (B, N, F)``: features sampled at the rays' pixels.
``densities(ray_feats (..., F), uv (..., 2), z (..., m)) -> sigma (..., m)``: the MLP on
(feature, positional code of u, v and of the normalised inverse depth), evaluated once
per ray for the ray's part and once per sample for the depth's part of its first layer
(the same MLP as on the concatenated input, without m copies of the feature).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from bevlab.models.backbones import ImageEncoder


def positional_code(x: torch.Tensor, frequencies: int) -> torch.Tensor:
    """(..., D) -> (..., D * (1 + 2 * frequencies)): x, sin(2^k pi x), cos(2^k pi x)."""
    if frequencies == 0:
        return x
    k = 2.0 ** torch.arange(frequencies, device=x.device, dtype=x.dtype) * math.pi
    a = (x[..., None] * k).flatten(-2)
    return torch.cat([x, a.sin(), a.cos()], -1)


class DensityField(nn.Module):
    """Args:
    encoder: an ``ImageEncoder`` (timm backbone merged FPN-style into one feature map).
    hidden, layers: width and number of hidden layers of the MLP.
    frequencies: positional-code frequencies of u, v and inverse depth.
    near, far: z-depth range (m) over which inverse depth is normalised to [-1, 1].
    """

    def __init__(
        self,
        encoder: ImageEncoder,
        hidden: int = 64,
        layers: int = 2,
        frequencies: int = 6,
        near: float = 1.0,
        far: float = 60.0,
    ):
        super().__init__()
        if not far > near > 0:
            raise ValueError(f"field: expected far > near > 0, got near={near}, far={far}")
        if layers < 1:
            raise ValueError(f"field.layers: expected >= 1, got {layers}")
        self.encoder, self.frequencies, self.near, self.far = encoder, frequencies, near, far
        code = 1 + 2 * frequencies
        self.ray_in = nn.Linear(encoder.out_channels + 2 * code, hidden)
        self.depth_in = nn.Linear(code, hidden, bias=False)
        mlp: list[nn.Module] = []
        for _ in range(layers - 1):
            mlp += [nn.ReLU(inplace=True), nn.Linear(hidden, hidden)]
        self.mlp = nn.Sequential(*mlp, nn.ReLU(inplace=True), nn.Linear(hidden, 1))

    def encode(self, image: torch.Tensor) -> torch.Tensor:
        return self.encoder(image)

    @staticmethod
    def ray_features(feats: torch.Tensor, uv: torch.Tensor) -> torch.Tensor:
        out = F.grid_sample(feats, uv[:, :, None], align_corners=False, padding_mode="border")
        return out[..., 0].transpose(1, 2)

    def inverse_depth_code(self, z: torch.Tensor) -> torch.Tensor:
        """Normalised inverse depth in [-1, 1] (near -> 1, far -> -1) of z-depths (m)."""
        d = (1 / z.clamp(min=1e-3) - 1 / self.far) / (1 / self.near - 1 / self.far)
        return 2 * d - 1

    def densities(self, ray_feats: torch.Tensor, uv: torch.Tensor, z: torch.Tensor):
        ray = self.ray_in(torch.cat([ray_feats, positional_code(uv, self.frequencies)], -1))
        dep = self.depth_in(
            positional_code(self.inverse_depth_code(z)[..., None], self.frequencies)
        )
        return F.softplus(self.mlp(ray[..., None, :] + dep)[..., 0])
