"""LSS-style ("lift, splat") lifting: image features pushed into the BEV.

From image features (B, C, Hf, Wf) of an image (H, W): a 1x1 convolution predicts, per
feature pixel, a softmax over ``depth_bins`` z-depth bins (uniform in metres over
``depth_range``) and ``channels`` context features. Each (pixel, bin) is a camera-frame
point d * K^-1 (u, v, 1) at the feature pixel's centre in image pixels, moved to the BEV
frame by the lifting pose (``frame``, see ``lifting``); its feature p(d) * context is summed
into the BEV cell that contains it when its height lies inside ``grid.z`` ("sum pooling",
one ``scatter_add``) -> (B, channels, Hb, Wb). Unlike the voxel liftings this pushes from
the image instead of pulling from the grid: a different view transformer for the same
renderer.
"""

from __future__ import annotations

import torch
from torch import nn

from bevlab.geometry import BEVGrid, pixel_grid, unproject_depth
from bevlab.models.lifting import check_frame, depth_range_of, lifting_pose


class SplatLifting(nn.Module):
    def __init__(
        self,
        grid: BEVGrid,
        in_channels: int,
        channels: int = 64,
        depth_bins: int = 48,
        depth_range=None,
        frame: str = "gravity",
    ):
        super().__init__()
        self.grid, self.frame = grid, check_frame(frame)
        near, far = depth_range_of(grid, depth_range)
        step = (far - near) / depth_bins
        self.register_buffer(
            "depths", near + (torch.arange(depth_bins) + 0.5) * step, persistent=False
        )
        self.depth_bins, self.channels = depth_bins, channels
        self.head = nn.Conv2d(in_channels, depth_bins + channels, 1)
        self.out_channels = channels

    def cells(self, K, T, feat_hw, image_hw) -> torch.Tensor:
        """Flat BEV cell index (B, D * Hf * Wf) of every frustum point; Hb * Wb where it
        falls outside the grid or its height band."""
        (Hf, Wf), (H, W) = feat_hw, image_hw
        px = pixel_grid(Hf, Wf, device=K.device, dtype=K.dtype)
        px = (px + 0.5) * torch.tensor([W / Wf, H / Hf], device=K.device, dtype=K.dtype) - 0.5
        D = self.depth_bins
        px = px.reshape(1, 1, -1, 2).expand(K.shape[0], D, -1, 2)
        depth = self.depths[None, :, None].expand(K.shape[0], D, Hf * Wf)
        cam = unproject_depth(px, depth, K[:, None, None]).reshape(K.shape[0], -1, 3)
        pts = cam @ T[:, :3, :3].transpose(1, 2) + T[:, None, :3, 3]
        rc, inside = self.grid.metric_to_cell(pts[..., :2])
        z0, z1 = self.grid.z
        keep = inside & (pts[..., 2] >= z0) & (pts[..., 2] < z1)
        Hb, Wb = self.grid.shape
        return torch.where(keep, rc[..., 0] * Wb + rc[..., 1], Hb * Wb)

    def splat(self, depth_prob, ctx, K, T_bev_cam, image_hw) -> torch.Tensor:
        """depth_prob (B, D, Hf, Wf), ctx (B, C, Hf, Wf) -> BEV features (B, C, Hb, Wb)."""
        B, C, Hf, Wf = ctx.shape
        vals = (depth_prob[:, None] * ctx[:, :, None]).reshape(B, C, -1)  # (B, C, D*Hf*Wf)
        idx = self.cells(K, lifting_pose(T_bev_cam, self.frame), (Hf, Wf), image_hw)
        Hb, Wb = self.grid.shape
        bev = vals.new_zeros(B, C, Hb * Wb + 1)
        bev.scatter_add_(2, idx[:, None].expand(-1, C, -1), vals)
        return bev[..., :-1].reshape(B, C, Hb, Wb)

    def forward(self, feats, K, T_bev_cam, image_hw):
        out = self.head(feats)
        p = out[:, : self.depth_bins].softmax(1)
        return self.splat(p, out[:, self.depth_bins :], K, T_bev_cam, image_hw)
