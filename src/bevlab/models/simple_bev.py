"""A monocular Simple-BEV: timm encoder, parameter-free voxel lifting, BEV U-Net decoder."""

from __future__ import annotations

import timm
import torch
import torch.nn.functional as F
from torch import nn

from bevlab.geometry import BEVGrid
from bevlab.models.lifting import VoxelLifting

MEAN = (0.485, 0.456, 0.406)
STD = (0.229, 0.224, 0.225)


class Encoder(nn.Module):
    """timm backbone, levels merged at the finest chosen stride into ``out_channels``."""

    def __init__(
        self,
        backbone: str = "resnet18",
        pretrained: bool = False,
        out_indices=(1, 2, 3),
        out_channels: int = 64,
        weights: str | None = None,
    ):
        super().__init__()
        self.net = timm.create_model(
            backbone,
            pretrained=pretrained and weights is None,
            features_only=True,
            out_indices=tuple(out_indices),
        )
        if weights:
            state = torch.load(weights, map_location="cpu", weights_only=True)
            missing, unexpected = self.net.load_state_dict(state, strict=False)
            if missing:
                raise ValueError(
                    f"{weights}: backbone weights miss {len(missing)} keys, e.g. {missing[:3]}"
                )
        chans = self.net.feature_info.channels()
        self.lateral = nn.ModuleList(nn.Conv2d(c, out_channels, 1) for c in chans)
        self.fuse = nn.Sequential(
            nn.Conv2d(out_channels, out_channels, 3, padding=1),
            nn.BatchNorm2d(out_channels),
            nn.ReLU(inplace=True),
        )
        self.register_buffer("mean", torch.tensor(MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        feats = self.net((image - self.mean) / self.std)
        size = feats[0].shape[-2:]
        x = sum(
            F.interpolate(lat(f), size=size, mode="bilinear", align_corners=False) if i else lat(f)
            for i, (lat, f) in enumerate(zip(self.lateral, feats))
        )
        return self.fuse(x)


class ResBlock(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int = 1):
        super().__init__()
        self.c1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.b1 = nn.BatchNorm2d(cout)
        self.c2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.b2 = nn.BatchNorm2d(cout)
        self.skip = (
            nn.Identity()
            if stride == 1 and cin == cout
            else nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))
        )

    def forward(self, x):
        return F.relu(self.b2(self.c2(F.relu(self.b1(self.c1(x))))) + self.skip(x))


class BEVDecoder(nn.Module):
    """ResNet-18-style BEV encoder-decoder with skips (Simple-BEV's decoder, smaller)."""

    def __init__(self, cin: int, width: int = 64, compress_kernel: int = 3):
        super().__init__()
        # BEV compression of the (C * Z)-channel lifted volume (Simple-BEV: 3x3)
        k = compress_kernel
        self.stem = nn.Sequential(
            nn.Conv2d(cin, width, k, padding=k // 2, bias=False),
            nn.BatchNorm2d(width),
            nn.ReLU(True),
        )
        self.l1 = ResBlock(width, width)
        self.l2 = ResBlock(width, 2 * width, 2)
        self.l3 = ResBlock(2 * width, 4 * width, 2)
        self.u2 = ResBlock(4 * width + 2 * width, 2 * width)
        self.u1 = ResBlock(2 * width + width, width)
        self.out_channels = width

    def forward(self, x):
        x1 = self.l1(self.stem(x))
        x2 = self.l2(x1)
        x3 = self.l3(x2)
        y = self.u2(
            torch.cat(
                [F.interpolate(x3, size=x2.shape[-2:], mode="bilinear", align_corners=False), x2], 1
            )
        )
        return self.u1(
            torch.cat(
                [F.interpolate(y, size=x1.shape[-2:], mode="bilinear", align_corners=False), x1], 1
            )
        )


class SimpleBEV(nn.Module):
    """``forward(image (B, 3, H, W) in [0, 1], K (B, 3, 3), T_bev_cam (B, 4, 4)) -> (B, C, Hb, Wb)``."""

    def __init__(
        self,
        grid: BEVGrid,
        num_classes: int,
        backbone: str = "resnet18",
        pretrained: bool = False,
        feat_channels: int = 64,
        z_bins: int = 8,
        lifting_frame: str = "gravity",
        bev_width: int = 64,
        compress_kernel: int = 3,
        weights: str | None = None,
    ):
        super().__init__()
        self.encoder = Encoder(backbone, pretrained, out_channels=feat_channels, weights=weights)
        self.lifting = VoxelLifting(grid, z_bins, lifting_frame)
        self.decoder = BEVDecoder(feat_channels * z_bins, bev_width, compress_kernel)
        self.head = nn.Conv2d(bev_width, num_classes, 1)

    def forward(
        self, image: torch.Tensor, K: torch.Tensor, T_bev_cam: torch.Tensor
    ) -> torch.Tensor:
        feats = self.encoder(image)
        bev = self.lifting(feats, K, T_bev_cam, image.shape[-2:])  # features span the whole image
        return self.head(self.decoder(bev))
