"""Volumetric rendering (thesis Eq. 3.10-3.13) and density sources."""

from __future__ import annotations

import torch
from torch import nn

from bevlab.geometry import BEVGrid, pixel_grid, unproject_depth
from bevlab.render.sampling import sample_bev


class StepDensity(nn.Module):
    """Density from a depth map: 0 in front of the surface, ``sigma`` behind it (the limit
    case of Eq. 3.15 as sigma -> inf). Called with sample z-depths (B, S, N, m) and the
    target depth (B, S, N); returns densities (B, S, N, m) per metre."""

    def __init__(self, sigma: float = 1e4):
        super().__init__()
        self.sigma = sigma

    def forward(self, z: torch.Tensor, depth: torch.Tensor, **_) -> torch.Tensor:
        behind = (z >= depth[..., None]) & (depth[..., None] > 0)
        return behind.to(z.dtype) * self.sigma


class WorldOccupancy(nn.Module):
    """Density from the synthetic world's exact voxel occupancy of the reference frame:
    ``sigma`` inside occupied voxels, 0 elsewhere (what a perfect density field would
    give; the scene is taken as static at the reference time). Called with sample points
    ``pts_bev`` (B, S, N, m, 3) in the reference BEV frame and ``occupancy`` (B, Z, Hb, Wb)
    bool on ``grid`` with Z equal height bins of its z band; returns (B, S, N, m)."""

    def __init__(self, sigma: float = 1e4):
        super().__init__()
        self.sigma = sigma

    def forward(
        self,
        z: torch.Tensor,
        pts_bev: torch.Tensor,
        occupancy: torch.Tensor | None,
        grid: BEVGrid,
        **_,
    ) -> torch.Tensor:
        if occupancy is None:
            raise ValueError(
                "renderer.density=WorldOccupancy needs the world's occupancy in the batch: "
                "use renderer=volumetric_world (it sets dataset.world.occupancy=true)"
            )
        B, Z, Hb, Wb = occupancy.shape
        dz = (grid.z[1] - grid.z[0]) / Z
        row = ((pts_bev[..., 0] - grid.x[0]) / grid.resolution).floor().long()
        col = ((grid.y[0] - pts_bev[..., 1]) / grid.resolution).floor().long()
        zb = ((pts_bev[..., 2] - grid.z[0]) / dz).floor().long()
        inside = (row >= 0) & (row < Hb) & (col >= 0) & (col < Wb) & (zb >= 0) & (zb < Z)
        b = torch.arange(B, device=z.device).view(B, *([1] * (pts_bev.dim() - 2)))
        idx = ((b * Z + zb.clamp(0, Z - 1)) * Hb + row.clamp(0, Hb - 1)) * Wb + col.clamp(0, Wb - 1)
        occ = occupancy.reshape(-1)[idx] & inside
        return occ.to(z.dtype) * self.sigma


class VolumetricRenderer(nn.Module):
    """Alpha-composite BEV semantics sampled at m points per target ray.

    Samples are uniform in disparity between ``near`` and ``far`` (z-depth, metres), with
    jitter in training. ``density(z, depth=, pts=, pts_bev=, occupancy=, grid=)`` returns
    (B, S, N, m) densities per metre (``pts``: target camera frame, ``pts_bev``: reference
    BEV frame); a source takes what it needs.
    Rays are processed in chunks of ``chunk`` pixels so that memory grows with points,
    not with points x samples x classes at once.
    """

    def __init__(
        self,
        grid: BEVGrid,
        density: nn.Module,
        samples: int = 32,
        near: float = 1.0,
        far: float = 60.0,
        jitter: bool = True,
        output: str = "logits",
        multilabel: bool = True,
        chunk: int = 8192,
    ):
        super().__init__()
        if not far > near > 0:
            raise ValueError(f"renderer: expected far > near > 0, got near={near}, far={far}")
        if samples < 1:
            raise ValueError(f"renderer.samples: expected >= 1, got {samples}")
        self.grid, self.density, self.m, self.near, self.far = grid, density, samples, near, far
        self.jitter, self.output, self.multilabel, self.chunk = jitter, output, multilabel, chunk

    def sample_depths(self, shape: tuple[int, ...], device, dtype) -> torch.Tensor:
        """z-depths (*shape, m) uniform in disparity, jittered within bins when training."""
        t = (torch.arange(self.m, device=device, dtype=dtype) + 0.5) / self.m
        if self.jitter and self.training:
            t = t + (torch.rand(*shape, self.m, device=device, dtype=dtype) - 0.5) / self.m
        else:
            t = t.expand(*shape, self.m)
        disp = 1 / self.near + t * (1 / self.far - 1 / self.near)
        return 1 / disp

    def forward(
        self,
        bev: torch.Tensor,
        tgt_depth: torch.Tensor,
        tgt_K: torch.Tensor,
        T_ref_tgt: torch.Tensor,
        T_bev_cam: torch.Tensor,
        occupancy: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Same signature and outputs as ``DepthRenderer.forward`` (plus the reference
        frame's ``occupancy`` for a density source that reads it); valid where the ray has
        a finite geometry (depth > 0) and accumulates weight inside the BEV extent."""
        B, S, H, W = tgt_depth.shape
        C = bev.shape[1]
        if self.output == "probs":
            bev = bev.sigmoid() if self.multilabel else bev.softmax(1)
        N = H * W
        px = pixel_grid(H, W, device=bev.device, dtype=bev.dtype).reshape(1, 1, -1, 2)
        depth = tgt_depth.reshape(B, S, N)
        T = T_bev_cam[:, None] @ T_ref_tgt
        outs, valids = [], []
        for lo in range(0, N, self.chunk):
            hi = min(N, lo + self.chunk)
            n = hi - lo
            z = self.sample_depths((B, S, n), bev.device, bev.dtype)  # (B, S, n, m)
            p = px[:, :, lo:hi, None].expand(B, S, n, self.m, 2)
            pts = unproject_depth(p, z, tgt_K[:, :, None, None])  # (B, S, n, m, 3)
            pb = pts @ T[:, :, None, :3, :3].transpose(-1, -2) + T[:, :, None, None, :3, 3]
            sigma = self.density(
                z,
                depth=depth[:, :, lo:hi],
                pts=pts,
                pts_bev=pb,
                occupancy=occupancy,
                grid=self.grid,
            )
            delta = torch.cat([z[..., 1:] - z[..., :-1], torch.full_like(z[..., :1], 1e10)], -1)
            alpha = 1 - torch.exp(-sigma * delta)
            trans = torch.cumprod(
                torch.cat([torch.ones_like(alpha[..., :1]), 1 - alpha[..., :-1] + 1e-10], -1), -1
            )
            w = alpha * trans  # (B, S, n, m)
            vals, inside = sample_bev(bev, pb.reshape(B, -1, 3), self.grid)
            vals = vals.reshape(B, C, S, n, self.m)
            w_in = w * inside.reshape(B, S, n, self.m)
            outs.append((vals * w_in[:, None]).sum(-1))  # (B, C, S, n)
            valids.append((w_in.sum(-1) > 0.5) & (depth[:, :, lo:hi] > 0))
        out = torch.cat(outs, -1).reshape(B, C, S, H, W).transpose(1, 2)
        return out, torch.cat(valids, -1).reshape(B, S, H, W)
