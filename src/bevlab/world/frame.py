"""Rendering one frame of the world: the camera view and the BEV ground truth.

Camera view: RGB, z-depth (m, 0 where the sky is seen), material and instance ids,
and the ground material behind any solid (for emulated labellers that miss objects).

BEV ground truth on a ``BEVGrid`` in the reference frame's BEV (body) frame: each cell
takes the material of what occupies its centre (objects over structures over tree
crowns -- for schemes whose BEV is a top-down view -- over the ground), mapped through
the label scheme. Valid = inside the field of view (the cell's ground point projects into
the image) AND visible AND not ignored. Visibility follows the scheme's
``occlusion_rule``: ``camera`` -- the segment from the camera to the cell's surface point
(the occupant's top or the ground) meets no other solid first (strict; KITTI-360- and
VS-Sim-like); ``pon`` -- as PON's nuScenes labels: some surface seen in the cell's image
column lies at or beyond the cell's range (permissive: cells behind a car are valid when
something farther is seen). Schemes with an occlusion class (vssim) label cells inside
the field of view that the camera cannot see with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from bevlab.geometry import (
    BEVGrid,
    CameraRig,
    invert,
    pixel_grid,
    points_to_bev,
    project,
    transform_points,
    unproject_depth,
)
from bevlab.world.appearance import shade
from bevlab.world.materials import OBJECTS, STRUCTURES, M
from bevlab.world.raycast import box_corners, cast, first_solid, rect_pairs
from bevlab.world.schemes import IGNORE, LabelScheme
from bevlab.world.town import Town


@dataclass
class View:
    """One rendered camera view, (H, W[, 3]) tensors."""

    rgb: torch.Tensor  # uint8 (H, W, 3)
    depth: torch.Tensor  # float32 z-depth, metres, 0 = no surface (sky)
    material: torch.Tensor  # long material ids
    instance: torch.Tensor  # long instance ids (0 = ground / sky)
    ground_material: torch.Tensor  # long: ground behind solids (sky where no ground)


def render_view(
    town: Town, rig: CameraRig, T_world_cam: torch.Tensor, t: float, frame_seed: int
) -> View:
    """Ray-cast the camera ``rig`` at true pose ``T_world_cam`` (4, 4) at time t (s)."""
    H, W = rig.height, rig.width
    boxes, mats, inst = town.solids_at(t)
    hits = cast(town, T_world_cam, rig.K(), W, H, boxes, mats, inst)
    box_z = torch.zeros(int(inst.max()) + 1 if len(inst) else 1, 2)
    box_z[inst] = torch.stack([boxes[:, 2], boxes[:, 6]], 1)
    rgb = shade(town, hits, box_z, frame_seed)
    depth = torch.where(torch.isfinite(hits.t), hits.t, torch.zeros_like(hits.t))
    return View(
        rgb=(rgb * 255 + 0.5).to(torch.uint8).reshape(H, W, 3),
        depth=depth.reshape(H, W),
        material=hits.material.reshape(H, W),
        instance=hits.instance.reshape(H, W),
        ground_material=hits.ground_material.reshape(H, W),
    )


def _occupants(
    town: Town,
    boxes,
    mats,
    inst,
    grid: BEVGrid,
    T_bev_world: torch.Tensor,
    xy: torch.Tensor,
    crowns: bool,
):
    """Per BEV cell (cells' world points xy (N, 2), row-major): occupying material (-1:
    none), instance id and top height. Priority: objects, then structures (buildings,
    walls, fences, trunks, hedges), then tree crowns (only if ``crowns``). Each solid is
    tested only against the cells of its bounding rectangle in the grid."""
    N = xy.shape[0]
    Hb, Wb = grid.shape
    prio_of = torch.where(torch.isin(mats, torch.tensor([M[o] for o in OBJECTS])), 3, 2)
    corners = box_corners(boxes)[:, :4, :]  # footprint corners, world
    fp = corners @ T_bev_world[:3, :3].T + T_bev_world[:3, 3]
    rc = grid.metric_to_index(fp[..., :2])
    lo, hi = rc.min(1).values, rc.max(1).values
    r0, r1 = lo[:, 0].floor().clamp(0, Hb).long(), hi[:, 0].ceil().clamp(-1, Hb - 1).long()
    c0, c1 = lo[:, 1].floor().clamp(0, Wb).long(), hi[:, 1].ceil().clamp(-1, Wb - 1).long()
    cell, b = rect_pairs(c0, c1, r0, r1, Wb)
    rel = xy[cell] - boxes[b, :2]
    c, s = torch.cos(boxes[b, 3]), torch.sin(boxes[b, 3])
    inside = ((rel[:, 0] * c + rel[:, 1] * s).abs() <= boxes[b, 4] / 2) & (
        (-rel[:, 0] * s + rel[:, 1] * c).abs() <= boxes[b, 5] / 2
    )
    cell, b = cell[inside], b[inside]
    # best priority per cell; ties: the taller solid
    key = prio_of[b].float() * 1000 + (boxes[b, 2] + boxes[b, 6]).clamp(-900, 900)
    best = torch.full((N,), -torch.inf).scatter_reduce(0, cell, key, "amax")
    win = key == best[cell]
    occ_mat = torch.full((N,), -1, dtype=torch.long)
    occ_inst = torch.zeros(N, dtype=torch.long)
    occ_top = torch.full((N,), -torch.inf)
    occ_mat[cell[win]] = mats[b[win]]
    occ_inst[cell[win]] = inst[b[win]]
    occ_top[cell[win]] = boxes[b[win], 2] + boxes[b[win], 6]
    sp = town.spheres
    if crowns and len(sp):
        d = (xy[:, None, :] - sp[None, :, :2]).norm(dim=-1)
        inside = d <= sp[None, :, 3]
        crown = inside.any(1) & (occ_mat < 0)
        j = torch.where(inside, d, torch.full_like(d, torch.inf)).argmin(1)
        occ_mat = torch.where(crown, town.sphere_material[j], occ_mat)
        occ_inst = torch.where(crown, town.sphere_instance[j], occ_inst)
        occ_top = torch.where(crown, sp[j, 2], occ_top)
    return occ_mat, occ_inst, occ_top


def _reach(
    depth: torch.Tensor, rig: CameraRig, grid: BEVGrid, cells: torch.Tensor, cell_u: torch.Tensor
) -> torch.Tensor:
    """PON's occlusion rule with the camera's own returns: a cell is visible when some
    surface seen in its image column lies at or beyond the cell's horizontal range from
    the camera (PON uses the LiDAR returns along the cell's camera ray)."""
    H, W = depth.shape
    K, T = rig.K(), rig.T_bev_cam()
    pts = points_to_bev(unproject_depth(pixel_grid(H, W).reshape(-1, 2), depth.reshape(-1), K), T)
    cam_xy = T[:2, 3]
    r_pix = torch.where(
        depth.reshape(-1) > 0, (pts[:, :2] - cam_xy).norm(dim=1), torch.zeros(H * W)
    )
    reach = r_pix.reshape(H, W).max(0).values  # (W,) per image column
    col = cell_u.round().long().clamp(0, W - 1)
    return (cells - cam_xy).norm(dim=1) <= reach[col] + grid.resolution / 2


def bev_truth(
    town: Town,
    scheme: LabelScheme,
    grid: BEVGrid,
    rig: CameraRig,
    T_world_cam: torch.Tensor,
    t: float,
    depth: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """BEV ground truth at the reference pose ``T_world_cam`` (true) and time t.

    The grid lies in the BEV frame of the rig's nominal ``T_bev_cam`` attached to the true
    camera (the vehicle body frame). ``depth`` (H, W) is the camera's rendered z-depth,
    needed by the ``pon`` occlusion rule. Returns ``labels`` -- multilabel (C, Hb, Wb)
    bool or multiclass (Hb, Wb) uint8 ids with 255 = ignore -- and ``valid`` (Hb, Wb).
    """
    Hb, Wb = grid.shape
    T_world_bev = T_world_cam @ invert(rig.T_bev_cam())
    cells = grid.cell_centres().reshape(-1, 2)
    cells3 = torch.cat([cells, torch.zeros(len(cells), 1)], 1)
    world = transform_points(T_world_bev, cells3)
    xy = world[:, :2]
    ground_mat = town.material_at(xy).long()
    ground_z = town.ground_height(xy)
    boxes, mats, inst = town.solids_at(t)
    occ_mat, occ_inst, occ_top = _occupants(
        town, boxes, mats, inst, grid, invert(T_world_bev), xy, scheme.crowns_occupy
    )

    # field of view: the ground point of the cell projects into the image
    gpt = torch.cat([xy, ground_z[:, None]], 1)
    T_cam_world = invert(T_world_cam)
    px, z = project(transform_points(T_cam_world, gpt), rig.K())
    fov = (
        (z > 0.1)
        & (px[:, 0] >= -0.5)
        & (px[:, 0] < rig.width - 0.5)
        & (px[:, 1] >= -0.5)
        & (px[:, 1] < rig.height - 0.5)
    )

    has_occ = occ_mat >= 0
    if scheme.occlusion_rule == "pon":
        if depth is None:
            raise ValueError("the 'pon' occlusion rule needs the rendered depth map")
        visible = _reach(depth, rig, grid, cells, px[:, 0]) & fov
    else:
        # the first solid on the segment camera -> surface point is the occupant
        target_z = torch.where(
            has_occ, torch.minimum(occ_top, ground_z + 50.0) - 0.05, ground_z + 0.02
        )
        target = torch.cat([xy, target_z[:, None]], 1)
        visible = torch.zeros(len(xy), dtype=torch.bool)
        idx = torch.nonzero(fov).flatten()
        if len(idx):
            tt, hit_inst = first_solid(
                T_world_cam,
                rig.K(),
                rig.width,
                rig.height,
                target[idx],
                boxes,
                inst,
                town.spheres,
                town.sphere_instance,
            )
            visible[idx] = (tt >= 1.0 - 1e-3) | (has_occ[idx] & (hit_inst == occ_inst[idx]))

    lut = scheme.material_bev_lut()  # (n_mat, C)
    occ_rows = torch.where(
        has_occ[:, None], lut[occ_mat.clamp(min=0)], torch.zeros(1, lut.shape[1], dtype=torch.bool)
    )
    occ_is_structure_or_obj = has_occ & torch.isin(
        occ_mat, torch.tensor([M[s] for s in STRUCTURES + OBJECTS])
    )
    if scheme.multilabel:
        labels = lut[ground_mat] | occ_rows
        # occupants outside the label set hide what is below them (PON: ignored boxes)
        ignored = (
            has_occ & ~occ_rows.any(1) & torch.isin(occ_mat, torch.tensor([M[o] for o in OBJECTS]))
        )
        valid = fov & visible & ~ignored
        return labels.T.reshape(-1, Hb, Wb), valid.reshape(Hb, Wb)
    ground_id = torch.where(
        lut[ground_mat].any(1),
        lut[ground_mat].float().argmax(1),
        torch.full_like(ground_mat, IGNORE),
    )
    occ_id = torch.where(
        occ_rows.any(1), occ_rows.float().argmax(1), torch.full_like(ground_mat, IGNORE)
    )
    ids = torch.where(occ_is_structure_or_obj, occ_id, ground_id)
    if scheme.occlusion_class is not None:
        ids = torch.where(
            fov & ~visible,
            torch.full_like(ids, scheme.bev_classes.index(scheme.occlusion_class)),
            ids,
        )
        valid = fov & (ids != IGNORE)
    else:
        valid = fov & visible & (ids != IGNORE)
    ids = torch.where(valid, ids, torch.full_like(ids, IGNORE))
    return ids.to(torch.uint8).reshape(Hb, Wb), valid.reshape(Hb, Wb)
