"""Kernel benchmarks: the world's frames per second, the depth renderer and the Simple-BEV
lifting against bare ``grid_sample`` calls, and how render+loss scales with target
frames, image size and volumetric samples."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from bevlab.bench.timing import timed
from bevlab.geometry import BEVGrid, CameraMount, intrinsics_from_hfov


def bench_world(frames: int = 12) -> dict:
    from bevlab.world.sequence import render_sequence
    from bevlab.world.spec import DatasetSpec
    from bevlab.world.town import Town

    torch.set_num_threads(1)
    spec = DatasetSpec.from_dict({"width": 192, "height": 96, "frames": frames})
    town = Town.generate(spec.town_seed("train", 0), spec.world)
    t = timed(lambda: render_sequence(spec, town, 0, "bench"), repeats=3, warmup=1)
    t_town = timed(
        lambda: Town.generate(spec.town_seed("train", 1), spec.world), repeats=3, warmup=0
    )
    return {
        "world/frames_per_s": frames / t,
        "world/frame_ms": 1000 * t / frames,
        "world/town_s": t_town,
        "world/target_frames_per_s": 25.0,
    }


def bench_depth_renderer(device: str, sync) -> dict:
    from bevlab.render import DepthRenderer
    from bevlab.render.segments import ObjectSegments

    grid = BEVGrid(x=(1.0, 33.0), y=(16.0, -16.0), resolution=0.5)
    B, S, H, W, C = 8, 8, 96, 192, 14
    K = intrinsics_from_hfov(70.0, W, H).to(device).expand(B, S, 3, 3)
    T_bev_cam = CameraMount(height=1.5).T_bev_cam().to(device).expand(B, 4, 4)
    T = torch.eye(4, device=device).expand(B, S, 4, 4)
    depth = torch.rand(B, S, H, W, device=device) * 30 + 2
    depth[..., : H // 2, :] = 80.0  # the upper half sees beyond the grid, as a road scene
    bev = torch.randn(B, C, *grid.shape, device=device, requires_grad=True)
    r = DepthRenderer(grid)

    def ours():
        r.render_pixels(bev, depth, K, T, T_bev_cam).values.sum().backward()

    M = r.render_pixels(bev.detach(), depth, K, T, T_bev_cam).values.shape[1]
    valid_points = torch.rand(B, 1, M // B, 2, device=device) * 2 - 1
    all_points = torch.rand(B, 1, S * H * W, 2, device=device) * 2 - 1

    def bare(coords):
        F.grid_sample(bev, coords, align_corners=False).sum().backward()

    # object-aware rendering (renderer=depth_objects): 17 % of the target pixels labelled
    # with an object class, the share of object target pixels on the nuScenes-like world v2
    names = [f"class_{c}" for c in range(C)]
    segments = ObjectSegments({n: 1.85 for n in names[4:]}, names, samples=4, reduce="max")
    aware = DepthRenderer(grid, segments=segments)
    on_object = torch.rand(B, S, H, W, device=device) < 0.17
    sem = torch.zeros(B, S, C, H, W, dtype=torch.bool, device=device)
    sem[:, :, 4], sem[:, :, 0] = on_object, ~on_object

    def objects():
        aware.render_pixels(bev, depth, K, T, T_bev_cam, tgt_semantics=sem).values.sum().backward()

    t_ours = timed(ours, sync=sync)
    t_objects = timed(objects, sync=sync)
    t_valid = timed(lambda: bare(valid_points), sync=sync)
    t_all = timed(lambda: bare(all_points), sync=sync)
    return {
        "render/depth_s": t_ours,
        "render/objects_s": t_objects,
        "render/objects_vs_depth": t_objects / t_ours,
        "render/valid_fraction": M / (B * S * H * W),
        "render/bare_grid_sample_s": t_valid,
        "render/bare_grid_sample_every_pixel_s": t_all,
        # the renderer's overhead: it samples its M valid points, the bare call as many
        "render/throughput_vs_grid_sample": t_valid / t_ours,
        # against sampling every pixel of the targets (what a dense renderer does)
        "render/throughput_vs_every_pixel": t_all / t_ours,
        "render/target_ratio": 0.8,
    }


def bench_lifting(device: str, sync) -> dict:
    from bevlab.models.lifting import VoxelLifting, project_points

    grid = BEVGrid(x=(1.0, 51.0), y=(25.0, -25.0), resolution=0.25)  # 200 x 200
    B, C, Hf, Wf = 4, 128, 28, 50
    lift = VoxelLifting(grid, C, 8).to(device)
    feats = torch.randn(B, C, Hf, Wf, device=device, requires_grad=True)
    K = intrinsics_from_hfov(64.0, 4 * Wf, 4 * Hf).to(device).expand(B, 3, 3)
    T = CameraMount(height=1.5).T_bev_cam().to(device).expand(B, 4, 4)

    def ours():
        lift(feats, K, T, (4 * Hf, 4 * Wf)).sum().backward()

    # the same coordinates, precomputed: the ratio is the overhead of projecting per call
    coords = project_points(lift.voxels, K, T, (4 * Hf, 4 * Wf))[0].view(B, 8 * 200, 200, 2)

    def bare():
        F.grid_sample(feats, coords, align_corners=False).sum().backward()

    t_ours, t_bare = timed(ours, repeats=5, sync=sync), timed(bare, repeats=5, sync=sync)
    return {
        "lifting/fwd_bwd_s": t_ours,
        "lifting/bare_grid_sample_s": t_bare,
        "lifting/cost_vs_grid_sample": t_ours / t_bare,
        "lifting/target_ratio": 1.1,
    }


def quick_render_sizes() -> tuple:
    """(grid, classes C, batch B, target H, W) of the default job at the quick profile."""
    from bevlab.data.label_space import LabelSpace
    from bevlab.sweep.trial import compose_train

    cfg = compose_train(["profile=quick"])
    w, space = cfg.dataset.world, LabelSpace.of(cfg.dataset)
    return space.grid, space.num_classes, cfg.data.batch_size, w.height, w.width


def render_loss_cost(grid, C, B, S, H, W, device, sync, renderer=None, repeats=5) -> float:
    """Median s of rendering a random BEV (B, C) into S targets of H x W, a balanced BCE on
    the result (eager) and its backward: the RendBEV work that is not the network."""
    from bevlab.losses import BalancedBCE
    from bevlab.render import DepthRenderer
    from bevlab.render.pixels import RenderedPixels

    r = renderer or DepthRenderer(grid)
    K = intrinsics_from_hfov(70.0, W, H).to(device).expand(B, S, 3, 3)
    T_bev_cam = CameraMount(height=1.5).T_bev_cam().to(device).expand(B, 4, 4)
    T = torch.eye(4, device=device).expand(B, S, 4, 4)
    depth = torch.rand(B, S, H, W, device=device) * 30 + 2
    depth[..., : H // 2, :] = 80.0  # the upper half sees beyond the grid, as a road scene
    target = torch.rand(B, S, C, H, W, device=device) > 0.8
    bev = torch.randn(B, C, *grid.shape, device=device, requires_grad=True)
    loss = BalancedBCE(C).to(device)

    def step():  # as BEVTask: the losses read the rendered pixels as (1, C, M)
        if hasattr(r, "render_pixels"):
            px = r.render_pixels(bev, depth, K, T, T_bev_cam)
        else:
            px = RenderedPixels.from_dense(*r(bev, depth, K, T, T_bev_cam))
        ones = torch.ones(1, px.index.numel(), dtype=torch.bool, device=device)
        loss(px.values[None], px.take(target)[None], ones).backward()

    return timed(step, repeats=repeats, warmup=1, sync=sync)


def bench_scaling(device: str, sync) -> dict:
    from bevlab.render import StepDensity, VolumetricRenderer

    grid, C, B, H, W = quick_render_sizes()
    frames = {S: render_loss_cost(grid, C, B, S, H, W, device, sync) for S in (1, 3, 8)}
    pixels = {f: render_loss_cost(grid, C, B, 2, f * H, f * W, device, sync) for f in (1, 2)}
    vol = {
        m: render_loss_cost(
            grid, C, 1, 1, H, W, device, sync, VolumetricRenderer(grid, StepDensity(), m), 3
        )
        for m in (16, 32, 64)
    }
    out = {f"scaling/frames_{S}_s": t for S, t in frames.items()}
    out.update({f"scaling/pixels_x{f * f}_s": t for f, t in pixels.items()})
    out.update({f"scaling/volumetric_{m}_s": t for m, t in vol.items()})
    out.update(
        {
            "scaling/frames_slope_s_per_frame": (frames[8] - frames[1]) / 7,
            "scaling/frames_vs_linear": frames[8] / frames[1] / 8,
            "scaling/pixels_vs_linear": pixels[2] / pixels[1] / 4,
            "scaling/volumetric_slope_s_per_sample": (vol[64] - vol[16]) / 48,
            "scaling/volumetric_vs_linear": vol[64] / vol[16] / 4,
            "scaling/target_vs_linear": 1.2,
        }
    )
    return out
