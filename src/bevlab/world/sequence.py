"""Rendering whole sequences: an ego drive through a town, every product of every frame."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from bevlab.geometry import CameraRig, invert
from bevlab.world.ego import Drive, body_poses, clear_lane
from bevlab.world.errors import predicted_depth, pseudolabels
from bevlab.world.frame import bev_truth, render_view
from bevlab.world.occupancy import occupancy_grid
from bevlab.world.spec import DatasetSpec
from bevlab.world.town import Town


@dataclass
class Frame:
    """All products of one frame (H x W images, Hb x Wb BEV)."""

    time: float
    T_world_cam: torch.Tensor  # (4, 4) true pose
    rgb: torch.Tensor  # (H, W, 3) uint8
    depth: torch.Tensor  # (H, W) float32 z-depth m, 0 = sky
    semantics: torch.Tensor  # (H, W) uint8 PV ids, 255 = ignore
    pseudo: torch.Tensor  # (H, W) uint8 emulated segmenter output
    depth_pred: torch.Tensor  # (H, W) float32 emulated depth model output
    instance: torch.Tensor  # (H, W) long
    bev: torch.Tensor  # (C, Hb, Wb) bool or (Hb, Wb) uint8
    bev_valid: torch.Tensor  # (Hb, Wb) bool
    occupancy: torch.Tensor | None = None  # (Z, Hb, Wb) bool, when spec.occupancy
    speed: torch.Tensor | None = None  # (H, W) float32 m/s of the seen object, when spec.speed


@dataclass
class RenderedSequence:
    seq_id: str
    town_seed: int
    rig: CameraRig
    frames: list[Frame]


def sequence_rig(spec: DatasetSpec, town_seed: int, seq: int) -> CameraRig:
    """The sequence's rig: the preset; of a mix of presets (Tables 4.3/4.4), one per
    sequence, cycling over the sequences of a split so that the mix is balanced;
    a random one when ``spec.rig_sampler`` is set."""
    if spec.rig_sampler is None:
        return spec.camera_rig(spec.sequence_index(town_seed, seq))
    g = torch.Generator().manual_seed(town_seed * 1000 + seq + 17)
    return spec.rig_sampler.sample(g, spec.width, spec.height)


def instance_speeds(town: Town) -> torch.Tensor:
    """(max instance + 1,) float32: each instance's speed (m/s, >= 0), 0 for what stands
    still (structures, parked objects, every object of a static world) and for id 0."""
    a = town.agents
    ids = torch.cat([town.box_instance, town.sphere_instance, a.instance])
    out = torch.zeros(int(ids.max()) + 1 if len(ids) else 1)
    if town.cfg.objects.moving and len(a):
        out[a.instance] = a.speed.abs()
    return out


def render_sequence(
    spec: DatasetSpec, town: Town, seq: int, seq_id: str, rig: CameraRig | None = None
) -> RenderedSequence:
    """Render sequence ``seq`` of ``town`` (deterministic in the town seed and ``seq``),
    with the spec's rig unless ``rig`` is given."""
    scheme = spec.label_scheme()
    grid = spec.bev_grid()
    rig = rig or sequence_rig(spec, town.seed, seq)
    g = torch.Generator().manual_seed(town.seed * 1000 + seq)
    times = torch.arange(spec.frames, dtype=torch.float32) / spec.fps
    drive = Drive.sample(town, float(times[-1]), g)
    local = Town(**{**town.__dict__, "agents": town.agents.subset(clear_lane(town, drive, times))})
    T_world_cam = body_poses(local, drive, times) @ rig.T_bev_cam()
    pv_lut = scheme.material_pv_lut()
    errs = spec.depth_errors()
    speed_of = instance_speeds(local) if spec.speed else None
    frames = []
    for k in range(spec.frames):
        t = float(times[k])
        fseed = town.seed * 100_000 + seq * 1000 + k
        view = render_view(local, rig, T_world_cam[k], t, fseed)
        sem = pv_lut[view.material]
        fg = torch.Generator().manual_seed(fseed)
        pseudo = pseudolabels(
            sem,
            view.instance,
            view.depth,
            pv_lut[view.ground_material],
            scheme,
            spec.pseudolabels,
            fg,
            spec.error_scale(),
        )
        dpred = predicted_depth(view.depth, errs, fg, spec.error_scale())
        bev, valid = bev_truth(local, scheme, grid, rig, T_world_cam[k], t, view.depth)
        occ = (
            occupancy_grid(local, t, T_world_cam[k] @ invert(rig.T_bev_cam()), grid)
            if spec.occupancy
            else None
        )
        frames.append(
            Frame(
                t,
                T_world_cam[k],
                view.rgb,
                view.depth,
                sem,
                pseudo,
                dpred,
                view.instance,
                bev,
                valid,
                occ,
                None if speed_of is None else speed_of[view.instance],
            )
        )
    return RenderedSequence(seq_id, town.seed, rig, frames)
