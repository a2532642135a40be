"""Volumetric rendering (thesis Eq. 3.10-3.13) and density sources."""

from __future__ import annotations

import torch
from torch import nn
from torch.utils.checkpoint import checkpoint

from bevlab.geometry import BEVGrid, pixel_grid, unproject_depth
from bevlab.render.sampling import sample_bev


def disparity_samples(
    shape: tuple[int, ...], m: int, near: float, far: float, jitter: bool, device=None, dtype=None
) -> torch.Tensor:
    """z-depths (*shape, m) in metres, uniform in disparity between ``near`` and ``far``
    (bin centres; with ``jitter``, uniform within each bin), increasing along the last dim."""
    t = (torch.arange(m, device=device, dtype=dtype) + 0.5) / m
    if jitter:
        t = t + (torch.rand(*shape, m, device=device, dtype=dtype) - 0.5) / m
    else:
        t = t.expand(*shape, m)
    return 1 / (1 / near + t * (1 / far - 1 / near))


def composite_weights(sigma: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """Rendering weights w_i = T_i (1 - exp(-sigma_i delta_i)) (thesis Eq. 3.11-3.12) of
    densities ``sigma`` (..., m) per metre at increasing z-depths ``z`` (..., m); the last
    sample's interval is unbounded, so any positive density there closes the ray."""
    delta = torch.cat([z[..., 1:] - z[..., :-1], torch.full_like(z[..., :1], 1e10)], -1)
    alpha = 1 - torch.exp(-sigma * delta)
    trans = torch.cumprod(
        torch.cat([torch.ones_like(alpha[..., :1]), 1 - alpha[..., :-1] + 1e-10], -1), -1
    )
    return alpha * trans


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
    jitter in training. ``density(z, depth=, pts=, pts_bev=, occupancy=, grid=, context=,
    rays=)`` returns (B, S, n, m) densities per metre for the n rays ``rays = (lo, hi)``
    (flat pixel indices) of each target (``pts``: target camera frame, ``pts_bev``:
    reference BEV frame); a source takes what it needs. A source with a ``prepare(
    tgt_image, pixels, (H, W))`` method (a learned field) gets its ``context`` from it
    once per call. With ``ray_stride`` s > 1 only every s-th pixel of every s-th row is
    rendered: outputs are (H', W') = (ceil(H / s), ceil(W / s)), and the caller compares
    them with ``targets[..., ::s, ::s]``. Densities never depend on the BEV, so they are
    computed without autograd; rays are processed in chunks of about ``chunk`` rays (over
    all B x S targets), and in training each chunk's sampling is recomputed in backward
    (activation checkpointing), so memory grows with one chunk's rays x samples x classes
    (or x the field's width), not with all of them.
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
        chunk: int = 65536,
        ray_stride: int = 1,
    ):
        super().__init__()
        if ray_stride < 1:
            raise ValueError(f"renderer.ray_stride: expected >= 1, got {ray_stride}")
        self.ray_stride = ray_stride
        if not far > near > 0:
            raise ValueError(f"renderer: expected far > near > 0, got near={near}, far={far}")
        if samples < 1:
            raise ValueError(f"renderer.samples: expected >= 1, got {samples}")
        self.grid, self.density, self.m, self.near, self.far = grid, density, samples, near, far
        self.jitter, self.output, self.multilabel, self.chunk = jitter, output, multilabel, chunk

    def forward(
        self,
        bev: torch.Tensor,
        tgt_depth: torch.Tensor,
        tgt_K: torch.Tensor,
        T_ref_tgt: torch.Tensor,
        T_bev_cam: torch.Tensor,
        occupancy: torch.Tensor | None = None,
        tgt_image: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Same signature and outputs as ``DepthRenderer.forward`` (plus the reference
        frame's ``occupancy`` and the target images (B, S, 3, H', W') for density sources
        that read them); valid where the ray has a finite geometry (depth > 0) and
        accumulates weight inside the BEV extent."""
        s = self.ray_stride
        rows, cols = tgt_depth.shape[-2:]
        tgt_depth = tgt_depth[..., ::s, ::s]
        B, S, H, W = tgt_depth.shape
        C = bev.shape[1]
        if self.output == "probs":
            bev = bev.sigmoid() if self.multilabel else bev.softmax(1)
        N = H * W
        px = pixel_grid(rows, cols, device=bev.device, dtype=bev.dtype)[::s, ::s].reshape(
            1, 1, -1, 2
        )
        depth = tgt_depth.reshape(B, S, N)
        T = T_bev_cam[:, None] @ T_ref_tgt
        prepare = getattr(self.density, "prepare", None)
        context = prepare(tgt_image, px[0, 0], (rows, cols)) if prepare is not None else None
        outs, valids = [], []
        step = max(1, self.chunk // (B * S))  # pixels per chunk
        for lo in range(0, N, step):
            hi = min(N, lo + step)
            n = hi - lo
            with torch.no_grad():
                z = disparity_samples(
                    (B, S, n),
                    self.m,
                    self.near,
                    self.far,
                    self.jitter and self.training,
                    bev.device,
                    bev.dtype,
                )  # (B, S, n, m)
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
                    context=context,
                    rays=(lo, hi),
                )
                w = composite_weights(sigma, z)  # (B, S, n, m)
                inside = self.grid.contains(pb[..., :2]) & torch.isfinite(pb).all(-1)
                w_in = w * inside
            if torch.is_grad_enabled() and bev.requires_grad:
                out = checkpoint(self._composite, bev, pb, w_in, use_reentrant=False)
            else:
                out = self._composite(bev, pb, w_in)
            outs.append(out)  # (B, C, S, n)
            valids.append((w_in.sum(-1) > 0.5) & (depth[:, :, lo:hi] > 0))
        out = torch.cat(outs, -1).reshape(B, C, S, H, W).transpose(1, 2)
        return out, torch.cat(valids, -1).reshape(B, S, H, W)

    def _composite(self, bev: torch.Tensor, pb: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        """sum_i w_i s(x_i): BEV (B, C, Hb, Wb) sampled at points pb (B, S, n, m, 3) with
        weights w (B, S, n, m) (zero outside the grid) -> (B, C, S, n)."""
        B, S, n, m = w.shape
        vals, _ = sample_bev(bev, pb.reshape(B, -1, 3), self.grid)
        return torch.einsum("bcsnm,bsnm->bcsn", vals.reshape(B, -1, S, n, m), w)
