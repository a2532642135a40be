"""Self-supervision of geometry by view synthesis (monodepth2 / Behind-the-Scenes).

Conventions: images (B, 3, H, W) in [0, 1]; z-depth (B, H, W) in metres of the
reference camera; ``T_ref_src`` (B, 4, 4) maps source-camera points into the reference
camera (the batch's ``T_ref_tgt``), so a reference point goes to the source by its inverse.
"""

from __future__ import annotations

import kornia
import torch
import torch.nn.functional as F

from bevlab.geometry import (
    in_image,
    invert,
    normalise_pixels,
    pixel_grid,
    project,
    transform_points,
    unproject_depth,
)


def warp_source(
    source: torch.Tensor,
    depth: torch.Tensor,
    K_ref: torch.Tensor,
    K_src: torch.Tensor,
    T_ref_src: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The reference view re-synthesised from ``source`` (B, 3, Hs, Ws): each reference
    pixel at its ``depth`` (B, H, W) is projected into the source (K_src (B, 3, 3)) and
    its colour sampled bilinearly. Returns (B, 3, H, W) and validity (B, H, W): in front
    of the source camera and inside its image."""
    B, H, W = depth.shape
    px = pixel_grid(H, W, device=depth.device, dtype=depth.dtype).expand(B, H, W, 2)
    pts = unproject_depth(px, depth, K_ref[:, None, None])
    pts_src = transform_points(invert(T_ref_src)[:, None], pts)
    uv, z = project(pts_src, K_src[:, None, None])
    Hs, Ws = source.shape[-2:]
    valid = (z > 0.1) & in_image(uv, Hs, Ws)
    warped = F.grid_sample(
        source, normalise_pixels(uv, Hs, Ws), align_corners=False, padding_mode="border"
    )
    return warped, valid


def photometric_error(a: torch.Tensor, b: torch.Tensor, ssim_weight: float = 0.85):
    """Per-pixel error (B, H, W) of images (B, 3, H, W): ssim_weight * (1 - SSIM) / 2 +
    (1 - ssim_weight) * L1, SSIM over 3x3 windows, both averaged over channels."""
    l1 = (a - b).abs().mean(1)
    ssim = kornia.metrics.ssim(a, b, window_size=3, padding="same").mean(1)
    return ssim_weight * (1 - ssim) / 2 + (1 - ssim_weight) * l1


def reconstruction_loss(
    image: torch.Tensor,
    sources: torch.Tensor,
    depth: torch.Tensor,
    K: torch.Tensor,
    src_K: torch.Tensor,
    T_ref_src: torch.Tensor,
    use: torch.Tensor,
    ssim_weight: float = 0.85,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The reference ``image`` (B, 3, H, W) re-synthesised from each of ``sources``
    (B, S, 3, H', W'; ``src_K`` (B, S, 3, 3), ``T_ref_src`` (B, S, 4, 4)) at ``depth``;
    per pixel, the minimum error over the sources where the projection is valid (monodepth2's
    per-pixel minimum: a pixel occluded in one source is explained by another). ``use``
    (B, S) bool leaves out sources (e.g. the reference frame itself). Returns the mean
    over pixels with at least one valid source, and that mask (B, H, W)."""
    B, S = sources.shape[:2]
    errs = []
    for s in range(S):
        warped, valid = warp_source(sources[:, s], depth, K, src_K[:, s], T_ref_src[:, s])
        err = photometric_error(image, warped, ssim_weight)
        errs.append(
            torch.where(valid & use[:, s, None, None], err, torch.full_like(err, torch.inf))
        )
    best = torch.stack(errs, 1).min(1).values
    ok = torch.isfinite(best)
    # the mean over ok pixels with no host synchronisation (none ok: 0, no gradient)
    loss = torch.where(ok, best, 0.0).sum() / ok.sum().clamp(min=1)
    return loss, ok


def edge_aware_smoothness(depth: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
    """monodepth2's smoothness of mean-normalised inverse depth (B, H, W), down-weighted
    across image edges of ``image`` (B, 3, H, W): a scalar."""
    disp = 1 / depth.clamp(min=1e-3)
    disp = disp / disp.mean((1, 2), keepdim=True).clamp(min=1e-6)
    return kornia.losses.inverse_depth_smoothness_loss(disp[:, None], image)
