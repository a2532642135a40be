"""Image encoders: a timm backbone whose feature levels are merged into one map.

``ImageEncoder(image (B, 3, H, W) in [0, 1]) -> (B, out_channels, H / s, W / s)`` where s
(``.stride``) is the reduction of the finest chosen level. ``out_indices`` picks the
levels (timm's numbering: 0 is the stem), ``output_stride`` is timm's (dilated last
stages for 8 or 16). Levels are merged as in Simple-BEV (``concat``: upsample to the
finest level, concatenate, two 3x3 convolutions) or as in an FPN (``sum``: 1x1 laterals
added, one 3x3 convolution). ``pretrained`` downloads timm's weights (no hub here: off by
default); ``weights`` is a local state_dict file of the timm model instead.
"""

from __future__ import annotations

from pathlib import Path

import timm
import torch
import torch.nn.functional as F
from torch import nn

MEAN = (0.485, 0.456, 0.406)
STD = (0.229, 0.224, 0.225)


def conv_bn_relu(cin: int, cout: int, k: int = 3) -> nn.Sequential:
    """k x k convolution (same size, no bias), BatchNorm, ReLU; used by every model part."""
    return nn.Sequential(
        nn.Conv2d(cin, cout, k, padding=k // 2, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class ImageEncoder(nn.Module):
    def __init__(
        self,
        backbone: str = "resnet18",
        out_indices=(1, 2, 3),
        out_channels: int = 64,
        merge: str = "sum",
        output_stride: int | None = None,
        pretrained: bool = False,
        weights: str | None = None,
    ):
        super().__init__()
        if merge not in ("sum", "concat"):
            raise ValueError(f"model.encoder.merge: expected 'sum' or 'concat', got '{merge}'")
        if backbone not in timm.list_models():
            raise ValueError(
                f"model.encoder.backbone: '{backbone}' is not a timm model "
                "(e.g. resnet18, resnet50, resnet101, efficientnet_b0 ... efficientnet_b4)"
            )
        extra = {"output_stride": output_stride} if output_stride else {}
        self.net = timm.create_model(
            backbone,
            pretrained=pretrained and weights is None,
            features_only=True,
            out_indices=tuple(out_indices),
            **extra,
        )
        if weights:
            self._load(Path(weights))
        chans = self.net.feature_info.channels()
        self.stride = self.net.feature_info.reduction()[0]
        self.merge, self.out_channels = merge, out_channels
        if merge == "sum":
            self.lateral = nn.ModuleList(nn.Conv2d(c, out_channels, 1) for c in chans)
            self.fuse = conv_bn_relu(out_channels, out_channels)
        else:
            self.fuse = nn.Sequential(
                conv_bn_relu(sum(chans), out_channels), conv_bn_relu(out_channels, out_channels)
            )
        self.register_buffer("mean", torch.tensor(MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(STD).view(1, 3, 1, 1), persistent=False)

    def _load(self, path: Path) -> None:
        if not path.is_file():
            raise FileNotFoundError(f"model.encoder.weights: no file {path}")
        state = torch.load(path, map_location="cpu", weights_only=True)
        state = state.get("state_dict", state)
        missing, _ = self.net.load_state_dict(state, strict=False)
        if missing:
            raise ValueError(
                f"{path}: backbone weights miss {len(missing)} keys, e.g. {missing[:3]}"
            )

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        feats = self.net((image - self.mean) / self.std)
        size = feats[0].shape[-2:]

        def up(x):
            return (
                x
                if x.shape[-2:] == size
                else F.interpolate(x, size=size, mode="bilinear", align_corners=False)
            )

        if self.merge == "sum":
            return self.fuse(sum(up(lat(f)) for lat, f in zip(self.lateral, feats)))
        return self.fuse(torch.cat([up(f) for f in feats], 1))
