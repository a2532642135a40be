"""The ground-plane homography used by inverse perspective mapping (thesis Eq. 2.13-2.14)."""

from __future__ import annotations

import torch

from bevlab.geometry.pose import invert


def ground_homography(K: torch.Tensor, T_bev_cam: torch.Tensor) -> torch.Tensor:
    """H (..., 3, 3) mapping BEV ground points (x, y, 1) (z = 0 in the BEV frame, metres)
    to homogeneous pixels: H = K [r1 r2 t] with [R | t] = T_cam_bev.

    The ground is assumed to be the plane z = 0 of the BEV frame; deviations of the real
    ground from that plane (slopes, camber, ego pitch) are the error IPM makes.
    """
    T_cam_bev = invert(T_bev_cam)
    M = torch.stack([T_cam_bev[..., :3, 0], T_cam_bev[..., :3, 1], T_cam_bev[..., :3, 3]], dim=-1)
    return K @ M


def apply_homography(
    H: torch.Tensor, xy: torch.Tensor, eps: float = 1e-6
) -> tuple[torch.Tensor, torch.Tensor]:
    """Pixels (..., N, 2) of ground points (..., N, 2) through H (..., 3, 3), and their
    homogeneous scale w (..., N) (w > 0: the point is in front of the camera)."""
    p = torch.cat([xy, torch.ones_like(xy[..., :1])], dim=-1) @ H.transpose(-1, -2)
    w = p[..., 2]
    return p[..., :2] / w.clamp(min=eps)[..., None], w
