"""Pinhole cameras: intrinsics, unprojection and projection.

Conventions (fixed here for all of bevlab):
    * camera frame is OpenCV: x right, y down, z forward (metres);
    * K is 3x3 in pixels, pixel centres at integer coordinates (pixel (0, 0) covers
      [-0.5, 0.5] x [-0.5, 0.5]);
    * ``depth`` is z-depth (metres along the optical axis), ``range`` is the Euclidean
      distance along the ray. z-depth unprojects with the unnormalised ray K^-1 p.
"""

from __future__ import annotations

import math

import torch
from kornia.geometry.camera.perspective import project_points, unproject_points


def _check_K(K: torch.Tensor) -> None:
    if K.shape[-2:] != (3, 3):
        raise ValueError(f"K must have shape (..., 3, 3), got {tuple(K.shape)}")


def intrinsics_from_hfov(
    hfov_deg: float, width: int, height: int, dtype=torch.float32
) -> torch.Tensor:
    """K (3, 3) of a centred pinhole with square pixels.

    ``hfov_deg`` is the horizontal field of view spanning the full image width
    (``width`` pixels of size 1 between the outer pixel edges): f = W / (2 tan(hfov/2)),
    principal point at the image centre ``((W - 1) / 2, (H - 1) / 2)``.
    """
    if not 0.0 < hfov_deg < 180.0:
        raise ValueError(f"hfov_deg must be in (0, 180), got {hfov_deg}")
    if width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    f = width / (2.0 * math.tan(math.radians(hfov_deg) / 2.0))
    return torch.tensor(
        [[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]], dtype=dtype
    )


def scale_intrinsics(K: torch.Tensor, sx: float, sy: float) -> torch.Tensor:
    """K (..., 3, 3) of an image resized by (sx, sy) = (W'/W, H'/H).

    Pixel centres stay at integer coordinates: c' = (c + 0.5) * s - 0.5, f' = f * s.
    """
    _check_K(K)
    S = K.new_tensor([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5], [0.0, 0.0, 1.0]])
    return S @ K


def crop_intrinsics(K: torch.Tensor, left: float, top: float) -> torch.Tensor:
    """K (..., 3, 3) of the crop whose top-left pixel was (left, top) in the original."""
    _check_K(K)
    K = K.clone()
    K[..., 0, 2] -= left
    K[..., 1, 2] -= top
    return K


def invert_intrinsics(K: torch.Tensor) -> torch.Tensor:
    """K^-1 (..., 3, 3)."""
    _check_K(K)
    return torch.linalg.inv(K)


def pixel_grid(height: int, width: int, device=None, dtype=torch.float32) -> torch.Tensor:
    """Pixel-centre coordinates (H, W, 2) as (u, v) = (column, row)."""
    v, u = torch.meshgrid(
        torch.arange(height, device=device, dtype=dtype),
        torch.arange(width, device=device, dtype=dtype),
        indexing="ij",
    )
    return torch.stack([u, v], dim=-1)


def unproject_depth(pixels: torch.Tensor, depth: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """Camera-frame points (..., 3) of pixels (..., 2) at z-depth (...,) metres.

    ``K`` (..., 3, 3) broadcasts against the leading dims of ``pixels`` after adding
    the point dims, e.g. pixels (B, N, 2), depth (B, N), K (B, 1, 3, 3).
    """
    _check_K(K)
    return unproject_points(pixels, depth[..., None], K, normalize=False)


def unproject_range(pixels: torch.Tensor, rng: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """Camera-frame points (..., 3) of pixels (..., 2) at Euclidean range (...,) metres."""
    _check_K(K)
    return unproject_points(pixels, rng[..., None], K, normalize=True)


def pixel_rays(pixels: torch.Tensor, K: torch.Tensor, normalize: bool = False) -> torch.Tensor:
    """Ray directions (..., 3) in the camera frame: K^-1 (u, v, 1), unit length if ``normalize``."""
    ones = torch.ones_like(pixels[..., :1])
    return unproject_points(pixels, ones, K, normalize=normalize)


def project(
    points: torch.Tensor, K: torch.Tensor, eps: float = 1e-6
) -> tuple[torch.Tensor, torch.Tensor]:
    """Project camera-frame points (..., 3) to pixels (..., 2) and z-depth (...,).

    Points with z <= eps get non-finite-safe pixels (z clamped to eps); callers mask
    with ``depth > eps``.
    """
    _check_K(K)
    z = points[..., 2]
    safe = torch.cat([points[..., :2], z.clamp(min=eps)[..., None]], dim=-1)
    return project_points(safe, K), z


def normalise_pixels(pixels: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """``grid_sample`` coordinates (..., 2) in [-1, 1] of pixels (u, v) (..., 2) of an image
    (height, width) with ``align_corners=False``: u_n = (2u + 1) / W - 1 (pixel centres at
    integer coordinates, so the image's outer edges map to -1 and 1)."""
    u, v = pixels[..., 0], pixels[..., 1]
    return torch.stack([(2 * u + 1) / width - 1, (2 * v + 1) / height - 1], -1)


def in_image(pixels: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Boolean (...,): pixel (u, v) lies inside the image [-0.5, W-0.5) x [-0.5, H-0.5)."""
    u, v = pixels[..., 0], pixels[..., 1]
    return (u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5)
