"""SE(3) poses as 4x4 matrices.

Conventions: ``T_a_b`` maps points in frame b to frame a (``x_a = T_a_b @ x_b``).
Quaternions are (w, x, y, z). Euler angles are radians; ``from_euler`` uses the
intrinsic Z-Y-X order (yaw about z, then pitch about the new y, then roll about the
new x): R = Rz(yaw) @ Ry(pitch) @ Rx(roll).
"""

from __future__ import annotations

import math

import torch
from kornia.geometry.conversions import quaternion_to_rotation_matrix
from kornia.geometry.linalg import compose_transformations, inverse_transformation


def _check_T(T: torch.Tensor, name: str = "T") -> None:
    if T.shape[-2:] != (4, 4):
        raise ValueError(f"{name} must have shape (..., 4, 4), got {tuple(T.shape)}")


def make_pose(R: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """T (..., 4, 4) from rotation (..., 3, 3) and translation (..., 3)."""
    T = torch.zeros(*R.shape[:-2], 4, 4, dtype=R.dtype, device=R.device)
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def compose(T_a_b: torch.Tensor, T_b_c: torch.Tensor) -> torch.Tensor:
    """T_a_c = T_a_b @ T_b_c, (..., 4, 4)."""
    _check_T(T_a_b, "T_a_b")
    _check_T(T_b_c, "T_b_c")
    if T_a_b.dim() == 3 and T_b_c.dim() == 3 and T_a_b.shape == T_b_c.shape:
        return compose_transformations(T_a_b, T_b_c)
    return T_a_b @ T_b_c


def invert(T: torch.Tensor) -> torch.Tensor:
    """Inverse of rigid transforms (..., 4, 4) via R^T (no general matrix inverse)."""
    _check_T(T)
    flat = T.reshape(-1, 4, 4)
    return inverse_transformation(flat).reshape(T.shape)


def relative_pose(T_world_ref: torch.Tensor, T_world_tgt: torch.Tensor) -> torch.Tensor:
    """T_ref_tgt = inv(T_world_ref) @ T_world_tgt, (..., 4, 4): target points into the reference."""
    return invert(T_world_ref) @ T_world_tgt


def transform_points(T_a_b: torch.Tensor, x_b: torch.Tensor) -> torch.Tensor:
    """Points (..., N, 3) in frame b to frame a; T_a_b (..., 4, 4) broadcasts over N."""
    _check_T(T_a_b, "T_a_b")
    R, t = T_a_b[..., :3, :3], T_a_b[..., :3, 3]
    return x_b @ R.transpose(-1, -2) + t[..., None, :]


def from_quaternion(q_wxyz: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """T (..., 4, 4) from a quaternion (..., 4) ordered (w, x, y, z) and translation (..., 3)."""
    if q_wxyz.shape[-1] != 4:
        raise ValueError(
            f"quaternion must have shape (..., 4) as (w, x, y, z), got {tuple(q_wxyz.shape)}"
        )
    q = q_wxyz / q_wxyz.norm(dim=-1, keepdim=True)
    return make_pose(quaternion_to_rotation_matrix(q), t)


def rot_x(a: torch.Tensor) -> torch.Tensor:
    """Rotation (..., 3, 3) by angle a (radians) about x, right-handed."""
    c, s, o, z = torch.cos(a), torch.sin(a), torch.ones_like(a), torch.zeros_like(a)
    return torch.stack([o, z, z, z, c, -s, z, s, c], dim=-1).reshape(*a.shape, 3, 3)


def rot_y(a: torch.Tensor) -> torch.Tensor:
    """Rotation (..., 3, 3) by angle a (radians) about y, right-handed."""
    c, s, o, z = torch.cos(a), torch.sin(a), torch.ones_like(a), torch.zeros_like(a)
    return torch.stack([c, z, s, z, o, z, -s, z, c], dim=-1).reshape(*a.shape, 3, 3)


def rot_z(a: torch.Tensor) -> torch.Tensor:
    """Rotation (..., 3, 3) by angle a (radians) about z, right-handed."""
    c, s, o, z = torch.cos(a), torch.sin(a), torch.ones_like(a), torch.zeros_like(a)
    return torch.stack([c, -s, z, s, c, z, z, z, o], dim=-1).reshape(*a.shape, 3, 3)


def from_euler(roll: torch.Tensor, pitch: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """Rotation (..., 3, 3) R = Rz(yaw) @ Ry(pitch) @ Rx(roll) (intrinsic Z-Y-X), radians."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def skew(w: torch.Tensor) -> torch.Tensor:
    """Skew-symmetric matrices (..., 3, 3) of vectors (..., 3)."""
    z = torch.zeros_like(w[..., 0])
    return torch.stack(
        [z, -w[..., 2], w[..., 1], w[..., 2], z, -w[..., 0], -w[..., 1], w[..., 0], z], dim=-1
    ).reshape(*w.shape, 3)


def perturb_pose(
    T: torch.Tensor,
    trans_sigma_m: float,
    rot_sigma_deg: float | tuple[float, float, float],
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Right-multiply each pose (..., 4, 4) by an independent random rigid motion.

    The noise is a translation ~ N(0, trans_sigma_m^2 I) (metres, in the posed frame)
    and a rotation R = Rz(e_z) Ry(e_y) Rx(e_x), e_axis ~ N(0, sigma_axis^2) (degrees in,
    per axis of the posed frame). Returns T @ T_noise.
    """
    _check_T(T)
    sig = torch.as_tensor(rot_sigma_deg, dtype=T.dtype).expand(3) * (math.pi / 180.0)
    shape = T.shape[:-2]
    e = torch.randn(*shape, 3, generator=generator, dtype=T.dtype).to(T.device) * sig.to(T.device)
    dt = torch.randn(*shape, 3, generator=generator, dtype=T.dtype).to(T.device) * trans_sigma_m
    noise = make_pose(from_euler(e[..., 0], e[..., 1], e[..., 2]), dt)
    return T @ noise
