"""SkyEye-style lifting: voxel sampling weighted by an implicit depth distribution.

From image features (B, C, Hf, Wf): a 1x1 convolution reduces them to ``channels`` and a
small head predicts a softmax over ``depth_bins`` z-depth bins (uniform in metres over
``depth_range``) per feature pixel. Each voxel centre (see ``lifting``) is projected into
the image; its feature is the reduced feature at its pixel times D * p(its depth bin at
that pixel) (D * p = 1 for a uniform distribution), read with one 4-D ``grid_sample`` of
the features and one 5-D ``grid_sample`` of the single-channel depth volume. The voxel
volume (B, channels, Z, Hb / s, Wb / s) is refined by 3D convolutions, averaged over height
and, with voxels s > 1 times the BEV cell (``voxel_resolution``: s = its ratio to the
grid's resolution, rounded), upsampled bilinearly -> (B, channels, Hb, Wb): SkyEye builds
its voxel grid at 1/8 of its BEV resolution (0.595 m voxels for 25/336 m cells), which at
KITTI-360's 704 x 768 grid is what makes its 3D convolutions fit (s = 1 there needed more
than 23 GB at batch 1 on the CPU). Plain BatchNorm replaces SkyEye's InPlaceABN (CUDA-only).
The 3D convolutions run channels-last (``torch.channels_last_3d``, weights and volume): the
same arithmetic, and the 3D block in NCDHW took about 1.7x as long for 16 channels
(docs/performance.md); the averaged BEV map is returned contiguous (NCHW), the layout the
2D decoder runs fastest in.
The depth distribution is learned only through the BEV output (implicit, as in SkyEye).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from bevlab.geometry import BEVGrid
from bevlab.models.backbones import conv_bn_relu
from bevlab.models.lifting import (
    check_frame,
    depth_range_of,
    lifting_pose,
    project_points,
    voxel_centres,
)


def conv3d_bn_relu(c: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv3d(c, c, 3, padding=1, bias=False), nn.BatchNorm3d(c), nn.ReLU(inplace=True)
    )


class DepthWeightedLifting(nn.Module):
    def __init__(
        self,
        grid: BEVGrid,
        in_channels: int,
        channels: int = 64,
        z_bins: int = 8,
        depth_bins: int = 48,
        depth_range=None,
        conv3d_layers: int = 2,
        frame: str = "gravity",
        voxel_resolution: float | None = None,
    ):
        super().__init__()
        self.out_hw = grid.shape
        stride = max(1, round((voxel_resolution or 0.0) / grid.resolution))
        if stride > 1:
            try:
                grid = BEVGrid(grid.x, grid.y, grid.resolution * stride, grid.z)
            except ValueError as e:
                raise ValueError(
                    f"model.view_transformer.voxel_resolution={voxel_resolution}: the BEV "
                    f"grid {self.out_hw} is not a whole number of {stride} x {stride}-cell "
                    f"voxels ({e})"
                ) from None
        self.grid, self.z_bins, self.frame = grid, z_bins, check_frame(frame)
        self.depth_bins, self.depth_range = depth_bins, depth_range_of(grid, depth_range)
        self.reduce = conv_bn_relu(in_channels, channels, 1)
        self.depth_head = nn.Sequential(
            *conv_bn_relu(in_channels, in_channels), nn.Conv2d(in_channels, depth_bins, 1)
        )
        layers = [conv3d_bn_relu(channels) for _ in range(conv3d_layers)]
        self.refine = nn.Sequential(*layers).to(memory_format=torch.channels_last_3d)
        self.out_channels = channels
        self.register_buffer("voxels", voxel_centres(grid, z_bins).reshape(-1, 3), persistent=False)

    def depth_distribution(self, feats: torch.Tensor) -> torch.Tensor:
        """(B, D, Hf, Wf) softmax over depth bins."""
        return self.depth_head(feats).softmax(1)

    def sample(self, feats, depth_prob, K, T_bev_cam, image_hw) -> torch.Tensor:
        """feats (B, C, Hf, Wf), depth_prob (B, D, Hf, Wf) -> voxel volume (B, C, Z, Hb, Wb)."""
        B = feats.shape[0]
        Z, (Hb, Wb) = self.z_bins, self.grid.shape
        coords, z = project_points(self.voxels, K, lifting_pose(T_bev_cam, self.frame), image_hw)
        near, far = self.depth_range
        d = 2 * (z - near) / (far - near) - 1  # align_corners=False over D bin centres
        f = F.grid_sample(feats, coords.view(B, Z * Hb, Wb, 2), align_corners=False)
        g = torch.cat([coords, d[..., None]], -1).view(B, 1, Z * Hb, Wb, 3)
        w = F.grid_sample(depth_prob[:, None], g, align_corners=False).view(B, 1, Z * Hb, Wb)
        return (f * (self.depth_bins * w)).view(B, -1, Z, Hb, Wb)

    def forward(self, feats, K, T_bev_cam, image_hw):
        vol = self.sample(
            self.reduce(feats), self.depth_distribution(feats), K, T_bev_cam, image_hw
        )
        vol = vol.contiguous(memory_format=torch.channels_last_3d)
        bev = self.refine(vol).mean(2).contiguous()
        if bev.shape[-2:] != self.out_hw:
            bev = F.interpolate(bev, size=self.out_hw, mode="bilinear", align_corners=False)
        return bev
