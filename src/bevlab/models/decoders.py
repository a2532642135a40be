"""BEV decoders: (B, in_channels, Hb, Wb) -> (B, out_channels, Hb, Wb), same grid.

``ResNetUNetDecoder`` is Simple-BEV's: an optional BEV compression of the lifted volume
(3x3 conv, InstanceNorm, GELU), a ResNet-18 trunk (7x7 stride-2 stem without max-pool,
three stages of two basic blocks at strides 2, 4, 8) and three upsample-and-add skips
back to the input resolution. ``ResidualDecoder`` keeps full resolution: a 1x1 projection
and dilated residual blocks (a context module in the spirit of SkyEye's BEV head).
Basic blocks are timm's.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from timm.models.resnet import BasicBlock
from torch import nn

from bevlab.models.backbones import conv_bn_relu


def stage(cin: int, cout: int, stride: int, blocks: int = 2, dilation: int = 1) -> nn.Sequential:
    down = (
        None
        if stride == 1 and cin == cout
        else nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))
    )
    layers = [BasicBlock(cin, cout, stride, down, dilation=dilation, first_dilation=dilation)]
    layers += [
        BasicBlock(cout, cout, dilation=dilation, first_dilation=dilation)
        for _ in range(blocks - 1)
    ]
    for b in layers:
        b.zero_init_last()  # as Simple-BEV's decoder (zero_init_residual)
    return nn.Sequential(*layers)


class UpsampleAdd(nn.Module):
    """x (B, cin, h, w) upsampled to the skip's size, 1x1 conv + InstanceNorm, + skip (B, cout, H, W)."""

    def __init__(self, cin: int, cout: int):
        super().__init__()
        self.proj = nn.Sequential(nn.Conv2d(cin, cout, 1, bias=False), nn.InstanceNorm2d(cout))

    def forward(self, x, skip):
        x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
        return self.proj(x) + skip


class ResNetUNetDecoder(nn.Module):
    def __init__(self, in_channels: int, width: int = 64, compressed: int | None = None):
        super().__init__()
        c = compressed or in_channels
        self.compress = (
            nn.Sequential(
                nn.Conv2d(in_channels, c, 3, padding=1, bias=False), nn.InstanceNorm2d(c), nn.GELU()
            )
            if compressed
            else nn.Identity()
        )
        self.stem = nn.Sequential(
            nn.Conv2d(c, width, 7, 2, 3, bias=False), nn.BatchNorm2d(width), nn.ReLU(inplace=True)
        )
        self.layer1 = stage(width, width, 1)
        self.layer2 = stage(width, 2 * width, 2)
        self.layer3 = stage(2 * width, 4 * width, 2)
        self.up3 = UpsampleAdd(4 * width, 2 * width)
        self.up2 = UpsampleAdd(2 * width, width)
        self.up1 = UpsampleAdd(width, c)
        self.out_channels = c

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x0 = self.compress(x)
        x1 = self.layer1(self.stem(x0))
        x2 = self.layer2(x1)
        y = self.up3(self.layer3(x2), x2)
        return self.up1(self.up2(y, x1), x0)


class ResidualDecoder(nn.Module):
    def __init__(self, in_channels: int, width: int = 64, dilations: Sequence[int] = (1, 2, 4, 1)):
        super().__init__()
        self.proj = conv_bn_relu(in_channels, width, 1)
        self.blocks = nn.Sequential(
            *(BasicBlock(width, width, dilation=d, first_dilation=d) for d in dilations)
        )
        self.out_channels = width

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.blocks(self.proj(x))
