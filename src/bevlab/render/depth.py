"""Depth-based rendering (thesis Eq. 3.14-3.16): one point per target pixel at its z-depth."""

from __future__ import annotations

import torch
from torch import nn

from bevlab.geometry import BEVGrid, pixel_grid
from bevlab.render.pixels import RenderedPixels
from bevlab.render.sampling import bev_coordinates, sample_bev, sample_bev_at
from bevlab.render.segments import ObjectSegments


class DepthRenderer(nn.Module):
    """Render BEV logits into target views using target depth maps.

    Args:
        grid: the BEV grid of the logits.
        push: metres to move each point further along its ray before sampling (vertical
            surfaces unproject onto footprint edges; a small push lands them inside).
        z_band: optional (low, high) BEV-frame heights of points that are supervised.
        output: ``logits`` (sample the logits) or ``probs`` (sample sigmoid/softmax).
        flow_iterations: fixed-point steps of the BEV-flow displacement (with ``flow``).
        segments: optional object-aware rendering (``render.segments``): pixels whose PV
            target is an object class are rendered over a segment behind their surface
            point; ``render_pixels`` then needs the targets.
    """

    def __init__(
        self,
        grid: BEVGrid,
        push: float = 0.0,
        z_band: tuple[float, float] | None = None,
        output: str = "logits",
        multilabel: bool = True,
        flow_iterations: int = 2,
        segments: ObjectSegments | None = None,
    ):
        super().__init__()
        self.flow_iterations, self.segments = flow_iterations, segments
        if output not in ("logits", "probs"):
            raise ValueError(f"renderer.output: expected 'logits' or 'probs', got '{output}'")
        self.grid, self.push, self.z_band, self.output, self.multilabel = (
            grid,
            push,
            z_band,
            output,
            multilabel,
        )

    def forward(
        self,
        bev: torch.Tensor,
        tgt_depth: torch.Tensor,
        tgt_K: torch.Tensor,
        T_ref_tgt: torch.Tensor,
        T_bev_cam: torch.Tensor,
        flow: torch.Tensor | None = None,
        tgt_dt: torch.Tensor | None = None,
        tgt_semantics: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Rendered (B, S, C, H, W), zero where invalid, and valid (B, S, H, W): the
        dense layout of ``render_pixels`` (same arguments)."""
        return self.render_pixels(
            bev, tgt_depth, tgt_K, T_ref_tgt, T_bev_cam, flow, tgt_dt, tgt_semantics
        ).dense()

    def render_pixels(
        self,
        bev: torch.Tensor,
        tgt_depth: torch.Tensor,
        tgt_K: torch.Tensor,
        T_ref_tgt: torch.Tensor,
        T_bev_cam: torch.Tensor,
        flow: torch.Tensor | None = None,
        tgt_dt: torch.Tensor | None = None,
        tgt_semantics: torch.Tensor | None = None,
    ) -> RenderedPixels:
        """
        Args:
            bev: (B, C, Hb, Wb); tgt_depth: (B, S, H, W) z-depth metres (<= 0: none);
            tgt_K: (B, S, 3, 3); T_ref_tgt: (B, S, 4, 4) target camera -> reference camera;
            T_bev_cam: (B, 4, 4) reference camera -> BEV.
            flow: optional (B, 2, Hb, Wb) BEV velocity (m/s, BEV x and y) and tgt_dt (B, S)
                seconds from the reference to each target frame: a point seen at p at time
                t + dt is sampled where it was at t, q = p - flow(q) dt (``flow_iterations``
                fixed-point steps from q = p), so moving objects can stay sharp.
            tgt_semantics: the PV targets, (B, S, C, H, W) bool or (B, S, H, W) ids, with
                ``segments``: where they name an object class, the pixel is rendered over
                the segment behind its surface point (``ObjectSegments``).
        Returns:
            the valid pixels (with depth, inside the grid and the height band), each
            sampled on its own sample's BEV: values (C, M).
        """
        B, S, H, W = tgt_depth.shape
        if self.output == "probs":
            bev = bev.sigmoid() if self.multilabel else bev.softmax(1)
        px = pixel_grid(H, W, device=bev.device, dtype=bev.dtype).reshape(-1, 2)
        p = torch.cat([px, torch.ones_like(px[:, :1])], -1)  # (N, 3) homogeneous pixels
        K_inv = torch.linalg.inv(tgt_K)  # (B, S, 3, 3)
        T = T_bev_cam[:, None] @ T_ref_tgt  # (B, S, 4, 4) target camera -> BEV
        # a point at z-depth d is t + d R K^-1 p: one (3 x 3) per target, one multiply-add
        # per pixel (thesis Eq. 3.14-3.15 with the pose folded into the ray)
        rays = p @ (T[..., :3, :3] @ K_inv).transpose(-1, -2)  # (B, S, N, 3) BEV metres per m
        depth = tgt_depth.reshape(B, S, -1)
        if self.push:  # push metres further along the ray = push / |K^-1 p| more z-depth
            ray_len = (p @ K_inv.transpose(-1, -2)).norm(dim=-1)
            depth = torch.where(depth > 0, depth + self.push / ray_len, depth)
        pts = torch.addcmul(T[..., None, :3, 3], depth[..., None], rays)  # (B, S, N, 3)
        if flow is not None:
            if tgt_dt is None:
                raise ValueError("a BEV flow needs tgt_dt, the targets' seconds from the reference")
            pts = self._displace(pts, flow, tgt_dt)
        uv, valid = bev_coordinates(pts, self.grid, self.z_band)  # (B, S, N, 2), (B, S, N)
        index = (valid & (depth > 0)).flatten().nonzero().squeeze(1)
        sample = index // (S * H * W)
        uv = uv.reshape(-1, 2)[index]
        if self.segments is None:
            return RenderedPixels(sample_bev_at(bev, uv, sample), index, (B, S, H, W))
        if flow is not None or tgt_semantics is None:
            raise ValueError(
                "renderer.segments: object-aware rendering needs the PV targets "
                "(tgt_semantics) and does not follow a BEV flow (motion.strategy=flow)"
            )
        segments = self.segments
        extent = segments.pixel_extent(tgt_semantics, self.multilabel, index)
        obj, seg_uv, inside = self._segment_points(segments, pts, rays, extent, index)
        M, Kp = index.numel(), segments.samples
        # the surface points and the segments' points in one sampling call (one atlas)
        both = sample_bev_at(
            bev,
            torch.cat([uv, seg_uv.reshape(-1, 2)]),
            torch.cat([sample, sample[obj].repeat_interleave(Kp)]),
        )
        values, seg = both[:, :M], both[:, M:].view(-1, obj.numel(), Kp)
        # points off the grid may sample a neighbouring map of the atlas: combine drops
        # them; a segment wholly off the grid keeps its surface point
        keep = inside.any(-1)
        combined = segments.combine(seg[:, keep], inside[keep])
        return RenderedPixels(values.index_copy(1, obj[keep], combined), index, (B, S, H, W))

    def _segment_points(
        self,
        segments: ObjectSegments,
        pts: torch.Tensor,
        rays: torch.Tensor,
        extent: torch.Tensor,
        index: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The points of the object pixels' ``segments`` (``ObjectSegments``), which run
        horizontally away from the camera. pts, rays (B, S, N, 3): BEV-frame surface points
        and rays (metres per metre of z-depth); extent (M,) metres of BEV distance at the
        valid pixels ``index`` (M,). Returns the object pixels (Mo,) (positions among the
        M), the normalised grid coordinates of their points (Mo, samples, 2) and whether
        each point is on the grid (Mo, samples)."""
        obj = (extent > 0).nonzero().squeeze(1)
        at = index[obj]
        ray = rays.reshape(-1, 3)[at, :2]
        step = ray / ray.norm(dim=-1, keepdim=True).clamp(min=1e-6)  # (Mo, 2) BEV direction
        along = extent[obj, None] * segments.fractions(pts.device, pts.dtype)  # (Mo, K) m
        q = pts.reshape(-1, 3)[at, None, :2] + along[..., None] * step[:, None]  # (Mo, K, 2)
        uv, inside = bev_coordinates(q, self.grid)
        return obj, uv, inside

    def _displace(
        self, pts: torch.Tensor, flow: torch.Tensor, tgt_dt: torch.Tensor
    ) -> torch.Tensor:
        """Points (B, S, N, 3) in the BEV frame at target times -> where they were at the
        reference time, by the BEV flow (module ``forward``)."""
        B, S, N, _ = pts.shape
        dt = tgt_dt.to(pts.dtype)[:, :, None, None]  # (B, S, 1, 1)
        xy = pts[..., :2]
        q = xy
        for _ in range(self.flow_iterations):
            v, _ = sample_bev(
                flow, torch.cat([q, pts[..., 2:]], -1).reshape(B, S * N, 3), self.grid
            )
            q = xy - v.reshape(B, 2, S, N).permute(0, 2, 3, 1) * dt
        return torch.cat([q, pts[..., 2:]], -1)
