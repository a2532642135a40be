"""Heads on BEV features (B, in_channels, Hb, Wb).

``SegmentationHead`` -> logits (B, num_classes, Hb, Wb).

Simple-BEV's head (3x3 conv, InstanceNorm, ReLU, 1x1 conv); its auxiliary centreness and
offset heads are not built. Logits are read per class with a sigmoid (multilabel) or a
softmax over classes (multiclass): the loss and metric choose, not the head.
"""

from __future__ import annotations

from torch import nn


class SegmentationHead(nn.Sequential):
    def __init__(self, in_channels: int, num_classes: int, hidden: int | None = None):
        h = hidden or in_channels
        super().__init__(
            nn.Conv2d(in_channels, h, 3, padding=1, bias=False),
            nn.InstanceNorm2d(h),
            nn.ReLU(inplace=True),
            nn.Conv2d(h, num_classes, 1),
        )


class FlowHead(nn.Sequential):
    """BEV flow (motion-aware RendBEV): (B, in_channels, Hb, Wb) -> (B, 2, Hb, Wb), the
    velocity of what occupies each cell at the reference time, m/s along the BEV frame's
    x (forward) and y (left). The last convolution starts at zero: no motion."""

    def __init__(self, in_channels: int, hidden: int = 32):
        super().__init__(
            nn.Conv2d(in_channels, hidden, 3, padding=1, bias=False),
            nn.BatchNorm2d(hidden),
            nn.ReLU(inplace=True),
            nn.Conv2d(hidden, 2, 1),
        )
        nn.init.zeros_(self[-1].weight)
        nn.init.zeros_(self[-1].bias)
