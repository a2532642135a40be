"""Vectorised ray casting against a town: boxes, spheres and the height-field ground.

Rays are ``origin (3,)`` + t * ``dirs (N, 3)`` in the town's world frame. With dirs the
world rotation of the unnormalised camera rays K^-1 (u, v, 1), the hit parameter t is
the z-depth in metres. All functions return +inf where nothing is hit.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from bevlab.world.materials import M
from bevlab.world.town import Town

_EPS = 1e-9


@dataclass
class Hits:
    """What each ray hit: (N,) tensors unless stated."""

    t: torch.Tensor  # ray parameter of the first hit (inf: sky)
    material: torch.Tensor  # material id (sky where nothing is hit)
    instance: torch.Tensor  # instance id, 0 for ground and sky
    normal: torch.Tensor  # (N, 3) world-frame unit normal
    point: torch.Tensor  # (N, 3) world-frame hit point
    ground_t: torch.Tensor  # ray parameter of the ground hit, ignoring solids (inf: none)
    ground_material: torch.Tensor  # ground material behind any solid (sky where no ground)
    dirs: torch.Tensor  # (N, 3) world-frame ray directions (unnormalised, t = z-depth)


def _slab(o_, d_, half):
    inv = 1.0 / torch.where(d_.abs() < _EPS, torch.full_like(d_, _EPS), d_)
    t1 = (-half - o_) * inv
    t2 = (half - o_) * inv
    return torch.minimum(t1, t2), torch.maximum(t1, t2)


def ray_box_pairs(
    origin: torch.Tensor, dirs: torch.Tensor, boxes: torch.Tensor, t_near: float = 1e-3
):
    """Slab test of P (ray, box) pairs against yaw-oriented boxes.

    Args:
        origin: (3,) shared or (P, 3) per-pair ray origins; dirs: (P, 3); boxes: (P, 7)
            as in town.py.
    Returns:
        t (P,) of the entry (inf: miss) and the local axis (P,) of the entered face
        (0: length, 1: width, 2: top/bottom).
    """
    c, s = torch.cos(boxes[:, 3]), torch.sin(boxes[:, 3])
    rel_x = origin[..., 0] - boxes[:, 0]
    rel_y = origin[..., 1] - boxes[:, 1]
    tx0, tx1 = _slab(rel_x * c + rel_y * s, dirs[:, 0] * c + dirs[:, 1] * s, boxes[:, 4] / 2)
    ty0, ty1 = _slab(-rel_x * s + rel_y * c, -dirs[:, 0] * s + dirs[:, 1] * c, boxes[:, 5] / 2)
    tz0, tz1 = _slab(origin[..., 2] - (boxes[:, 2] + boxes[:, 6] / 2), dirs[:, 2], boxes[:, 6] / 2)
    t_enter = torch.maximum(torch.maximum(tx0, ty0), tz0)
    t_exit = torch.minimum(torch.minimum(tx1, ty1), tz1)
    hit = (t_enter <= t_exit) & (t_enter > t_near)
    axis = torch.stack([tx0, ty0, tz0], 1).argmax(1)
    return torch.where(hit, t_enter, torch.full_like(t_enter, torch.inf)), axis


def ray_sphere_pairs(
    origin: torch.Tensor, dirs: torch.Tensor, spheres: torch.Tensor, t_near: float = 1e-3
):
    """First intersection t (P,) of P (ray, sphere) pairs; spheres (P, 4) = (cx, cy, cz, r)."""
    oc = origin - spheres[:, :3]
    a = (dirs * dirs).sum(-1)
    b = (oc * dirs).sum(-1)
    cc = (oc * oc).sum(-1) - spheres[:, 3] ** 2
    disc = b * b - a * cc
    t = (-b - disc.clamp(min=0).sqrt()) / a
    return torch.where((disc >= 0) & (t > t_near), t, torch.full_like(t, torch.inf))


def nearest_per_ray(n_rays: int, ray: torch.Tensor, t: torch.Tensor, *payload: torch.Tensor):
    """Reduce pair hits to the nearest per ray: t (n_rays,) (inf: none) and, per payload
    tensor (P,), its value at that nearest pair (-1 where none)."""
    t_min = torch.full((n_rays,), torch.inf).scatter_reduce(0, ray, t, "amin")
    win = torch.isfinite(t) & (t == t_min[ray])
    out = []
    for p in payload:
        v = torch.full((n_rays,), -1, dtype=p.dtype)
        v[ray[win]] = p[win]
        out.append(v)
    return (t_min, *out)


def rect_pairs(
    c0: torch.Tensor, c1: torch.Tensor, r0: torch.Tensor, r1: torch.Tensor, width: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Every (cell, rect) pair of integer rectangles [c0, c1] x [r0, r1] (inclusive; empty
    where c1 < c0 or r1 < r0) on a row-major grid ``width`` wide: cell indices (P,) and
    rect indices (P,)."""
    w = (c1 - c0 + 1).clamp(min=0)
    h = (r1 - r0 + 1).clamp(min=0)
    n = w * h
    rect = torch.repeat_interleave(torch.arange(len(n)), n)
    local = torch.arange(int(n.sum())) - torch.repeat_interleave(n.cumsum(0) - n, n)
    ws = w[rect]
    return (r0[rect] + local // ws) * width + c0[rect] + local % ws, rect


def image_rects(
    T_cam_world: torch.Tensor, K: torch.Tensor, width: int, height: int, corners: torch.Tensor
) -> tuple[torch.Tensor, ...]:
    """Inclusive pixel rectangles (c0, c1, r0, r1), each (Ns,), bounding each solid's
    projected corners (Ns, 8, 3) world; solids reaching behind the camera get the whole
    image, solids entirely behind it or outside the image an empty rectangle."""
    cam = corners @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    z = cam[..., 2]
    uv = (cam[..., :2] / z.clamp(min=1e-3)[..., None]) @ K[:2, :2].T + K[:2, 2]
    behind = (z < 0.05).any(1)
    lo, hi = uv.min(1).values, uv.max(1).values
    outside = ~behind & (
        (hi[:, 0] < -0.5) | (lo[:, 0] > width - 0.5) | (hi[:, 1] < -0.5) | (lo[:, 1] > height - 0.5)
    )
    empty = (z < 0.05).all(1) | outside
    c0 = torch.where(behind, 0.0, lo[:, 0]).floor().clamp(0, width - 1).long()
    c1 = torch.where(behind, width - 1.0, hi[:, 0]).ceil().clamp(-1, width - 1).long()
    r0 = torch.where(behind, 0.0, lo[:, 1]).floor().clamp(0, height - 1).long()
    r1 = torch.where(behind, height - 1.0, hi[:, 1]).ceil().clamp(-1, height - 1).long()
    c1 = torch.where(empty, c0 - 1, c1)
    return c0, c1, r0, r1


def image_pairs(
    T_cam_world: torch.Tensor, K: torch.Tensor, width: int, height: int, corners: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Candidate (pixel, solid) pairs: pixels (P,) row-major inside each solid's projected
    bounding rectangle (``image_rects``), and solid indices (P,)."""
    return rect_pairs(*image_rects(T_cam_world, K, width, height, corners), width)


def box_corners(boxes: torch.Tensor) -> torch.Tensor:
    """World corners (Nb, 8, 3) of yaw-oriented boxes (Nb, 7)."""
    sx = torch.tensor([-1, 1, 1, -1, -1, 1, 1, -1.0]) * 0.5
    sy = torch.tensor([-1, -1, 1, 1, -1, -1, 1, 1.0]) * 0.5
    sz = torch.tensor([0, 0, 0, 0, 1, 1, 1, 1.0])
    c, s = torch.cos(boxes[:, 3:4]), torch.sin(boxes[:, 3:4])
    lx, ly = sx * boxes[:, 4:5], sy * boxes[:, 5:6]
    x = boxes[:, 0:1] + lx * c - ly * s
    y = boxes[:, 1:2] + lx * s + ly * c
    z = boxes[:, 2:3] + sz * boxes[:, 6:7]
    return torch.stack([x, y, z], -1)


def sphere_corners(spheres: torch.Tensor) -> torch.Tensor:
    """World corners (Ns, 8, 3) of the axis-aligned cubes bounding spheres (Ns, 4)."""
    sgn = torch.tensor(
        [[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=torch.float32
    )
    return spheres[:, None, :3] + sgn[None] * spheres[:, None, 3:4]


def ray_ground(town: Town, origin: torch.Tensor, dirs: torch.Tensor, t_max: float, iters: int = 6):
    """Rays against the height field by fixed-point iteration t <- (h(p(t)) - o_z) / d_z.

    Converges for the gentle slopes of the world; rays that do not descend, or that
    would hit beyond t_max (in ray parameter units), get inf. Returns t (N,).
    """
    down = torch.nonzero(dirs[:, 2] < -1e-6).flatten()  # only these can meet the ground
    dz, dxy = dirs[down, 2], dirs[down, :2]
    t = (town.ground_height(origin[:2]) - origin[2]) / dz
    for _ in range(iters):
        p = origin[:2] + t.clamp(0, t_max)[:, None] * dxy
        t = (town.ground_height(p) - origin[2]) / dz
    out = torch.full((len(dirs),), torch.inf)
    out[down] = torch.where((t > 0) & (t < t_max), t, torch.full_like(t, torch.inf))
    return out


def cast(
    town: Town,
    T_world_cam: torch.Tensor,
    K: torch.Tensor,
    width: int,
    height: int,
    boxes: torch.Tensor,
    box_material: torch.Tensor,
    box_instance: torch.Tensor,
) -> Hits:
    """First hits of the camera's pixel rays against the town at one instant.

    Rays are those of the pinhole (K, width x height) at ``T_world_cam`` (4, 4), row-major,
    unnormalised (t = z-depth). ``boxes`` are the solids at that instant (``Town.solids_at``).
    Each solid is tested only against the pixels of its projected bounding rectangle.
    """
    from bevlab.geometry import pixel_grid, pixel_rays

    N = width * height
    if len(boxes) == 0:  # one unreachable box keeps the gathers below well-defined
        boxes = torch.tensor([[0.0, 0.0, -1e5, 0.0, 0.1, 0.1, 0.1]])
        box_material, box_instance = torch.tensor([M["sky"]]), torch.tensor([0])
    R, origin = T_world_cam[:3, :3], T_world_cam[:3, 3]
    dirs = pixel_rays(pixel_grid(height, width).reshape(-1, 2), K) @ R.T
    T_cam_world = torch.linalg.inv(T_world_cam)
    max_dist = town.cfg.max_distance

    near = (boxes[:, :2] - origin[:2]).norm(dim=1) - 0.5 * boxes[:, 4:6].norm(dim=1) < max_dist
    bsel = torch.nonzero(near).flatten()
    pix, b = image_pairs(T_cam_world, K, width, height, box_corners(boxes[bsel]))
    b = bsel[b]
    t_p, axis_p = ray_box_pairs(origin, dirs[pix], boxes[b])
    t_box, i_box, axis = nearest_per_ray(N, pix, t_p, b, axis_p)

    sp = town.spheres
    pix_s, j = image_pairs(T_cam_world, K, width, height, sphere_corners(sp))
    t_s = ray_sphere_pairs(origin, dirs[pix_s], sp[j])
    t_sph, i_sph = nearest_per_ray(N, pix_s, t_s, j)
    t_gnd = ray_ground(town, origin, dirs, max_dist)

    t = torch.minimum(torch.minimum(t_box, t_sph), t_gnd)
    point = origin + t.clamp(max=1e6)[:, None] * dirs
    finite_g = torch.isfinite(t_gnd)
    gpoint = (
        origin[:2] + torch.where(finite_g, t_gnd, torch.zeros_like(t_gnd))[:, None] * dirs[:, :2]
    )
    ground_mat = torch.where(finite_g, town.material_at(gpoint).long(), torch.full((N,), M["sky"]))

    is_box = torch.isfinite(t_box) & (t_box <= t)
    is_sph = torch.isfinite(t_sph) & (t_sph <= t) & ~is_box
    is_gnd = finite_g & (t_gnd <= t) & ~is_box & ~is_sph

    material = torch.full((N,), M["sky"], dtype=torch.long)
    instance = torch.zeros(N, dtype=torch.long)

    gi = i_box.clamp(min=0)
    material = torch.where(is_box, box_material[gi], material)
    instance = torch.where(is_box, box_instance[gi], instance)
    yaw = boxes[gi, 3]
    ca, sa, zero = torch.cos(yaw), torch.sin(yaw), torch.zeros_like(yaw)
    n_box = torch.where(
        (axis == 0)[:, None],
        torch.stack([ca, sa, zero], 1),
        torch.where(
            (axis == 1)[:, None],
            torch.stack([-sa, ca, zero], 1),
            torch.stack([zero, zero, torch.ones_like(yaw)], 1),
        ),
    )
    n_box = -torch.sign((n_box * dirs).sum(-1, keepdim=True)) * n_box

    si = i_sph.clamp(min=0)
    material = torch.where(is_sph, town.sphere_material[si] if len(sp) else material, material)
    instance = torch.where(is_sph, town.sphere_instance[si] if len(sp) else instance, instance)
    n_sph = point - sp[si, :3] if len(sp) else torch.zeros_like(point)
    n_sph = n_sph / n_sph.norm(dim=1, keepdim=True).clamp(min=1e-6)

    material = torch.where(is_gnd, ground_mat, material)
    # ground normal from the smooth height field's gradient (kerbs are too small to shade)
    gx, gy = town.height_gradient(point[:, :2])
    n_g = torch.stack([-gx, -gy, torch.ones_like(gx)], 1)
    n_g = n_g / n_g.norm(dim=1, keepdim=True)
    normal = torch.where(is_box[:, None], n_box, torch.where(is_sph[:, None], n_sph, n_g))
    return Hits(
        t=t,
        material=material,
        instance=instance,
        normal=normal,
        point=point,
        ground_t=t_gnd,
        ground_material=ground_mat,
        dirs=dirs,
    )


def first_solid(
    T_world_cam: torch.Tensor,
    K: torch.Tensor,
    width: int,
    height: int,
    targets: torch.Tensor,
    boxes: torch.Tensor,
    box_instance: torch.Tensor,
    spheres: torch.Tensor,
    sphere_instance: torch.Tensor,
):
    """Segments from the camera centre to targets (N, 3) world: parameter in (0, 1] of the
    first solid hit (inf: none) and its instance id (0: none). Used for BEV visibility.

    A solid is tested only against targets whose image column lies inside the solid's
    projected column range (targets sorted by column, one ``searchsorted`` per solid).
    """
    N = len(targets)
    origin = T_world_cam[:3, 3]
    T_cam_world = torch.linalg.inv(T_world_cam)
    cam = targets @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    col = cam[:, 0] / cam[:, 2].clamp(min=1e-3) * K[0, 0] + K[0, 2]
    order = torch.argsort(col)
    col_sorted = col[order]
    dirs = targets - origin

    def pairs(corners):
        c0, c1, _, _ = image_rects(T_cam_world, K, width, height, corners)
        lo = torch.searchsorted(col_sorted, c0.float() - 0.5)
        hi = torch.searchsorted(col_sorted, c1.float() + 0.5)
        n = (hi - lo).clamp(min=0)
        solid = torch.repeat_interleave(torch.arange(len(n)), n)
        local = torch.arange(int(n.sum())) - torch.repeat_interleave(n.cumsum(0) - n, n)
        return order[lo[solid] + local], solid

    ray_b, bb = pairs(box_corners(boxes))
    t_b, _ = ray_box_pairs(origin, dirs[ray_b], boxes[bb], t_near=1e-4)
    ray_s, ss = pairs(sphere_corners(spheres))
    t_s = ray_sphere_pairs(origin, dirs[ray_s], spheres[ss], t_near=1e-4)
    t, inst = nearest_per_ray(
        N,
        torch.cat([ray_b, ray_s]),
        torch.cat([t_b, t_s]),
        torch.cat([box_instance[bb], sphere_instance[ss]]),
    )
    return t, inst.clamp(min=0)
