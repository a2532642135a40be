"""Benchmarks: ``python -m bevlab.bench [--device cpu|cuda] [--out bench/results.json]``.

Each figure is the median of repeated runs after warm-up; ratios are measured in the same
run (these machines are noisy). Figures so far:
    * world: full frames per second (RGB, depth, PV semantics, pseudolabels, predicted
      depth, BEV ground truth and mask) at 192x96 px and a 64x64 BEV, one thread;
    * depth renderer vs a bare ``grid_sample`` of as many points and channels as it
      samples (its valid pixels; throughput ratio, forward + backward), and vs one of
      every target pixel (what a dense renderer samples);
    * Simple-BEV lifting vs a bare 4-D ``grid_sample`` on precomputed coordinates;
    * every model of ``conf/model``: parameters, inference latency at batch 1 and peak
      memory at the ``quick`` sizes (synthetic nuScenes-like world, CPU widths) and the
      ``full`` sizes (nuScenes as in the thesis: 896x448 px, 200x196 BEV, the papers'
      backbones and widths), each in a fresh process so that peaks do not mix.
    * the training step of the default job (RendBEV, quick profile) split into data wait,
      forward, render+loss and backward+optimiser; dataloader samples/s from the on-disk
      cache; peak resident memory of a short default ``bevlab-train`` in its own process;
    * scaling of render+loss (forward + backward) with target frames (1, 3, 8) and image
      size (1x, 4x pixels), and of volumetric rendering with samples per ray (16, 32, 64):
      each as the cost per unit of work at the largest setting over the smallest (1.0 is
      linear; fixed overheads make it smaller);
    * a RendBEV training step with volumetric rendering through a density field (m = 32,
      64) against the depth-based step (KITTI-360-like world): time ratio and memory;
    * the default job's training step (loss terms compiled) with them eager, under bf16
      autocast and with the network compiled too, against the default fp32 step
      (``loss.compile``, ``trainer.precision`` and ``model.compile`` options);
    * the training step and render+loss with glibc's default allocator (a fresh process)
      against this run's, which keeps freed memory for reuse as training does by default
      (``trainer.keep_freed_memory``, ``bevlab.allocator``; ``--allocator glibc`` runs
      every figure with glibc's default);
    * this machine's peaks (matmul and 3x3 convolution in fp32 and bf16, copy bandwidth)
      and the default training step's FLOPs, seconds and utilisation of them by phase
      (forward, backward, optimiser) in fp32, bf16 autocast and channels-last memory
      (``--only utilisation`` runs these and the next figure alone);
    * scheduling: one run on all threads against two runs side by side on half each.
A busy machine (1-minute load above a quarter of the cores before the run) is reported
in the results and on the console: its figures are not comparable.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch
import torch.nn.functional as F

from bevlab.allocator import keep_freed_memory, release_freed_memory
from bevlab.formats.files import atomic_write_bytes
from bevlab.geometry import BEVGrid, CameraMount, intrinsics_from_hfov


def timed(fn, repeats: int = 7, warmup: int = 2, sync=lambda: None) -> float:
    """Median wall time (s) of ``fn()``."""
    for _ in range(warmup):
        fn()
    sync()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        sync()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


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
    from bevlab.jobs import bev_grid
    from bevlab.sweep.trial import compose_train

    cfg = compose_train(["profile=quick"])
    w = cfg.dataset.world
    return bev_grid(cfg), len(cfg.dataset.class_names), cfg.data.batch_size, w.height, w.width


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


def bench_training_step(device: str, steps: int = 30) -> dict:
    """The default job's training step, split (StepTimer, after 5 warm-up steps), and the
    dataloader's samples/s on the cached dataset; no checkpoints, no evaluation."""
    import tempfile

    import lightning as L

    from bevlab.jobs import build_datamodule, build_task, estimate_class_weights
    from bevlab.lit.callbacks import StepTimer
    from bevlab.sweep.trial import compose_train

    cfg = compose_train(["profile=quick", f"trainer.max_steps={steps}"])
    dm = build_datamodule(cfg, "rendbev")
    dm.prepare_data()
    dm.setup("fit")
    loader = dm.train_dataloader()
    it = iter(loader)
    next(it)  # workers started
    n, t0 = 0, time.perf_counter()
    for _ in range(10):
        n += len(next(it)["meta"])
    samples_per_s = n / (time.perf_counter() - t0)
    del it
    task = build_task(cfg, "rendbev")
    with tempfile.TemporaryDirectory() as tmp:
        estimate_class_weights(task, dm, Path(tmp))
    timer = StepTimer(skip=5)
    trainer = L.Trainer(
        accelerator="gpu" if device == "cuda" else "cpu",
        devices=1,
        max_steps=steps,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        limit_val_batches=0,
        num_sanity_val_steps=0,
        callbacks=[timer],
    )
    trainer.fit(task, datamodule=dm)
    split = timer.summary(task)
    step = split["time/step"]
    return {
        **{f"step/{k.split('/')[1]}_s": v for k, v in split.items()},
        "step/data_share": split["time/data"] / step,
        "step/render_loss_share": split["time/render_loss"] / step,
        "step/target_data_share": 0.05,
        "step/target_render_loss_share": 0.10,
        "data/samples_per_s": samples_per_s,
        "data/num_workers": cfg.data.num_workers,
    }


def bench_volumetric_step(device: str, sync) -> dict:
    """One RendBEV training step (forward, render+loss, backward, optimiser) on the
    KITTI-360-like quick world with depth-based rendering and with volumetric rendering
    through a density field (``renderer=volumetric_field``, m = 32 and 64 samples; an
    untrained field costs what a trained one does): seconds, and the peak rise of resident
    memory during a step (CPU) or of allocated memory (CUDA)."""
    import tempfile

    from hydra.utils import instantiate

    from bevlab.jobs import build_datamodule, build_task
    from bevlab.sweep.trial import compose_train

    base = ["profile=quick", "+experiment=kitti360_rendbev", "dataset=synthetic_kitti360"]
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, extra in (
            ("depth", []),
            ("volumetric_32", ["renderer=volumetric_field", "renderer.samples=32"]),
            ("volumetric_64", ["renderer=volumetric_field", "renderer.samples=64"]),
        ):
            cfg = compose_train([*base, *extra])
            if extra:
                field = instantiate(cfg.field.model)
                ckpt = Path(tmp) / "field.ckpt"
                sd = {f"field.{k}": v for k, v in field.state_dict().items()}
                torch.save({"state_dict": sd}, ckpt)
                cfg.renderer.density.checkpoint = str(ckpt)
            dm = build_datamodule(cfg, "rendbev")
            dm.prepare_data()
            dm.setup("fit")
            batch = next(iter(dm.train_dataloader()))
            batch = {k: v.to(device) if torch.is_tensor(v) else v for k, v in batch.items()}
            task = build_task(cfg, "rendbev").to(device).train()
            opt = torch.optim.AdamW([p for p in task.parameters() if p.requires_grad], 1e-4)

            def step(task=task, batch=batch, opt=opt):
                opt.zero_grad()
                task.training_step(batch, 0).backward()
                opt.step()

            out[f"volstep/{name}_s"] = timed(step, repeats=3, warmup=1, sync=sync)
            if device == "cuda":
                torch.cuda.reset_peak_memory_stats()
                before = torch.cuda.memory_allocated()
                step()
                out[f"volstep/{name}_mib"] = (torch.cuda.max_memory_allocated() - before) / 2**20
            else:
                out[f"volstep/{name}_mib"] = peak_rss_rise(step)
    for m in (32, 64):
        out[f"volstep/volumetric_{m}_vs_depth"] = (
            out[f"volstep/volumetric_{m}_s"] / out["volstep/depth_s"]
        )
    return out


def bench_step_options(device: str, sync, repeats: int = 5) -> dict:
    """The default job's training step (forward, render+loss, backward, optimiser; one
    cached batch) as it runs by default (fp32, the network eager, the loss terms compiled)
    against the loss terms eager (``loss.compile=false``), under bf16 autocast (what
    ``trainer.precision=bf16-mixed`` runs) and with the network compiled too
    (``model.compile=true``), timed interleaved so that the ratios share the machine's
    state; each variant's first step (compilation included) is reported apart."""
    from bevlab.jobs import build_datamodule, build_task
    from bevlab.sweep.trial import compose_train

    cfg = compose_train(["profile=quick"])
    dm = build_datamodule(cfg, "rendbev")
    dm.prepare_data()
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    batch = {k: v.to(device) if torch.is_tensor(v) else v for k, v in batch.items()}

    def stepper(overrides: list[str], bf16: bool = False):
        task = build_task(compose_train(["profile=quick", *overrides]), "rendbev")
        task = task.to(device).train()
        opt = torch.optim.AdamW([p for p in task.parameters() if p.requires_grad], 1e-4)

        def step():
            opt.zero_grad()
            with torch.autocast(device, dtype=torch.bfloat16, enabled=bf16):
                loss = task.training_step(batch, 0)
            loss.backward()
            opt.step()
            sync()

        return step

    steps = {
        "fp32": stepper([]),
        "eager_loss": stepper(["loss.compile=false"]),
        "bf16": stepper([], bf16=True),
        "compiled": stepper(["model.compile=true"]),
    }
    out = {}
    for name in list(steps):
        t0 = time.perf_counter()
        try:
            steps[name]()  # warm-up, and compilation where there is any
            out[f"options/{name}_first_step_s"] = time.perf_counter() - t0
        except Exception as e:  # inductor needs a C++ compiler (CPU) or Triton (CUDA)
            out[f"options/{name}_error"] = f"{type(e).__name__}: {str(e)[:200]}"
            del steps[name]
    times = {name: [] for name in steps}
    for _ in range(repeats):
        for name, step in steps.items():
            t = time.perf_counter()
            step()
            times[name].append(time.perf_counter() - t)
    for name, ts in times.items():
        out[f"options/{name}_step_s"] = statistics.median(ts)
    for name in set(steps) - {"fp32"}:
        out[f"options/{name}_vs_fp32"] = out[f"options/{name}_step_s"] / out["options/fp32_step_s"]
    return out


def cached_batch(cfg, device: str) -> dict:
    """The first training batch of ``cfg``'s datamodule, on ``device``."""
    from bevlab.jobs import build_datamodule

    dm = build_datamodule(cfg, "rendbev")
    dm.prepare_data()
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    return {k: v.to(device) if torch.is_tensor(v) else v for k, v in batch.items()}


UTILISATION_VARIANTS = {  # name: (bf16 autocast, channels-last network and image)
    "fp32": (False, False),
    "fp32_channels_last": (False, True),
    "bf16": (True, False),
    "bf16_channels_last": (True, True),
}


def bench_utilisation(device: str, sync, rounds: int = 5) -> dict:
    """The default job's training step (quick profile, one cached batch) in its three
    phases (``bevlab.utilisation``): FLOPs, seconds and utilisation of this machine's
    peaks (fp32 and bf16 matmul; the optimiser against the copy bandwidth), for fp32 as
    trained by default and for bf16 autocast and channels-last memory, each alone and
    together; variants are timed interleaved, round by round, so their ratios share the
    machine's state."""
    from bevlab.jobs import build_task
    from bevlab.sweep.trial import compose_train
    from bevlab.utilisation import (
        PHASES,
        count_phases,
        cpu_features,
        machine_peaks,
        optimizer_bytes,
        step_phases,
    )

    out = machine_peaks(device, sync) | (cpu_features() if device == "cpu" else {})
    # without native bf16 (e.g. AVX2 only) a bf16 step takes minutes: not timed
    native_bf16 = out["peak/matmul_bf16_gflops"] > out["peak/matmul_fp32_gflops"]
    cfg = compose_train(["profile=quick"])
    batch = cached_batch(cfg, device)
    phases, opt_bytes = {}, 0
    for name, (bf16, channels_last) in UTILISATION_VARIANTS.items():
        if bf16 and not native_bf16:
            out[f"util/{name}/skipped"] = (
                f"bf16 matmul {out['peak/matmul_bf16_gflops']:.1f} GFLOP/s, below fp32's "
                f"{out['peak/matmul_fp32_gflops']:.0f}: no native bf16 here, not timed"
            )
            continue
        torch.manual_seed(0)
        task = build_task(cfg, "rendbev").to(device).train()
        b = dict(batch)
        if channels_last:
            task = task.to(memory_format=torch.channels_last)
            b["image"] = b["image"].contiguous(memory_format=torch.channels_last)
        opt = torch.optim.AdamW([p for p in task.parameters() if p.requires_grad], 1e-4)
        phases[name] = step_phases(task, b, opt, bf16=bf16, sync=sync)
        for p in PHASES:  # warm-up: compiled loss terms, oneDNN primitives, moments
            phases[name][p]()
        opt_bytes = optimizer_bytes(opt)
    flops = count_phases(phases["fp32"])
    times = {name: {p: [] for p in PHASES} for name in phases}
    for _ in range(rounds):
        for name, ph in phases.items():
            for p in PHASES:
                t = time.perf_counter()
                ph[p]()
                times[name][p].append(time.perf_counter() - t)
    for p in PHASES:
        out[f"util/{p}_gflop"] = flops[p] / 1e9
    out["util/optimizer_mbytes"] = opt_bytes / 1e6
    for name, ts in times.items():
        for p in PHASES:
            s = statistics.median(ts[p])
            out[f"util/{name}/{p}_s"] = s
            if p == "optimizer":
                out[f"util/{name}/{p}_of_copy_bw"] = opt_bytes / s / 1e9 / out["peak/copy_gbps"]
                continue
            rate = flops[p] / s / 1e9
            out[f"util/{name}/{p}_gflops"] = rate
            out[f"util/{name}/{p}_of_fp32_peak"] = rate / out["peak/matmul_fp32_gflops"]
            out[f"util/{name}/{p}_of_bf16_peak"] = rate / out["peak/matmul_bf16_gflops"]
        step = sum(out[f"util/{name}/{p}_s"] for p in PHASES)
        out[f"util/{name}/step_s"] = step
        rate = (flops["forward"] + flops["backward"]) / step / 1e9
        out[f"util/{name}/step_gflops"] = rate
        out[f"util/{name}/step_of_fp32_peak"] = rate / out["peak/matmul_fp32_gflops"]
        out[f"util/{name}/step_of_bf16_peak"] = rate / out["peak/matmul_bf16_gflops"]
        out[f"util/{name}/step_vs_fp32"] = step / out.get("util/fp32/step_s", step)
    return out


def step_time(device: str, threads: int, steps: int = 4) -> float:
    """Median seconds of the default job's fp32 training step on ``threads`` threads (one
    cached batch); run alone in its process (``--step-time THREADS``)."""
    from bevlab.jobs import build_task
    from bevlab.sweep.trial import compose_train
    from bevlab.utilisation import PHASES, step_phases

    torch.set_num_threads(threads)
    cfg = compose_train(["profile=quick"])
    batch = cached_batch(cfg, device)
    task = build_task(cfg, "rendbev").to(device).train()
    opt = torch.optim.AdamW([p for p in task.parameters() if p.requires_grad], 1e-4)
    ph = step_phases(task, batch, opt)
    return timed(lambda: [ph[p]() for p in PHASES], repeats=steps, warmup=1)


def bench_scheduling(device: str) -> dict:
    """How the report's matrix uses a CPU: the training step on all of this machine's
    threads (one run at a time) against two runs side by side on half the threads each
    (two processes started together): matrix throughput of the pair over the single
    run (> 1: running two at once finishes the matrix sooner)."""
    threads = torch.get_num_threads()
    half = max(1, threads // 2)

    def launch(n: int) -> subprocess.Popen:
        cmd = [sys.executable, "-m", "bevlab.bench", "--device", device, "--step-time", str(n)]
        return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def result(proc: subprocess.Popen) -> float:
        stdout, stderr = proc.communicate()
        if proc.returncode:
            raise RuntimeError(f"benchmark of the step time: {stderr[-2000:]}")
        return float(stdout.strip().splitlines()[-1])

    one = result(launch(threads))
    pair = [launch(half), launch(half)]
    pair_s = [result(p) for p in pair]
    out = {
        "schedule/threads": threads,
        "schedule/one_run_step_s": one,
        "schedule/pair_step_s": max(pair_s),
        "schedule/pair_throughput_vs_one": 2 * one / max(pair_s),
    }
    return out


def bench_allocator(device: str) -> dict:
    """The training step and render+loss at 1 and 8 target frames with glibc's default
    allocator, in a fresh process (``--allocator glibc --step-only``): what
    ``trainer.keep_freed_memory=false`` runs; this run keeps freed memory, as training
    does by default (``bevlab.allocator``)."""
    r = subprocess.run(
        [sys.executable, "-m", "bevlab.bench", "--device", device]
        + ["--allocator", "glibc", "--step-only"],
        capture_output=True,
        text=True,
        check=False,
    )
    if r.returncode:
        raise RuntimeError(f"benchmark with glibc's allocator: {r.stderr[-2000:]}")
    return {f"glibc/{k}": v for k, v in json.loads(r.stdout.strip().splitlines()[-1]).items()}


def step_figures(device: str, sync) -> dict:
    """The figures that the allocator moves most: the training step, render+loss at 1 and
    8 target frames."""
    grid, C, B, H, W = quick_render_sizes()
    out = {f"frames_{S}_s": render_loss_cost(grid, C, B, S, H, W, device, sync) for S in (1, 8)}
    step = bench_training_step(device)
    return out | {k.split("/")[1]: step[k] for k in ("step/step_s", "step/render_loss_s")}


def bench_train_memory(steps: int = 30) -> dict:
    """Peak resident memory (MiB) of ``bevlab-train trainer.max_steps=<steps>`` (the
    default job, quick profile) in its own process, with its evaluation, as its
    metrics.json reports it (``run.peak_memory``: the child's own high-water mark; the
    ``ru_maxrss`` that ``wait4`` gives would count this process' memory at the fork)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        p = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "bevlab.cli.train",
                f"trainer.max_steps={steps}",
                "trainer.progress_bar=false",
                f"hydra.run.dir={tmp}/run",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        if p.wait():
            raise RuntimeError(f"benchmark of bevlab-train: {p.stderr.read().decode()[-2000:]}")
        peak = json.loads((Path(tmp) / "run" / "metrics.json").read_text())["peak_rss_mib"]
    return {"train/peak_rss_mib": peak, "train/target_peak_rss_mib": 4096}


def machine_load() -> dict:
    load = os.getloadavg()[0]
    busy = load > 0.25 * (os.cpu_count() or 1)
    if busy:
        print(
            f"bench: the machine is busy (1-minute load {load:.1f} on {os.cpu_count()} cores): "
            "its figures are not comparable; rerun on an idle machine",
            file=sys.stderr,
        )
    return {"machine/load_1min": load, "machine/busy": busy}


def rss_mib() -> float:
    """Current resident set size of this process (MiB), from /proc (Linux)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def peak_rss_rise(fn, interval: float = 0.001) -> float:
    """The highest rise (MiB) of the resident set over its value before ``fn()``, polled
    every ``interval`` seconds by a thread while ``fn`` runs (torch ops release the GIL).
    The memory the allocator keeps (``bevlab.allocator``) is given back first, so that
    ``fn`` maps what it needs anew."""
    import gc
    import threading

    gc.collect()
    release_freed_memory()
    base, peak, done = rss_mib(), [0.0], threading.Event()

    def poll():
        while not done.is_set():
            peak[0] = max(peak[0], rss_mib() - base)
            time.sleep(interval)

    t = threading.Thread(target=poll, daemon=True)
    t.start()
    try:
        fn()
    finally:
        done.set()
        t.join()
    return max(peak[0], rss_mib() - base)


MODELS = ("simple_bev", "skyeye", "lss")
SIZES = {"quick": ["profile=quick"], "full": ["profile=full", "dataset=nuscenes"]}


def bench_one_model(name: str, size: str, device: str) -> dict:
    """Latency (s, batch 1, inference) and peak memory (MiB) of one model; meant to run
    alone in its process (``--one-model name:size``). On CPU the memory is the highest
    rise of the resident set during the first inference (activations and workspace;
    ``peak_rss_rise``); on CUDA the peak allocated then (weights included)."""
    from bevlab.jobs import build_model
    from bevlab.sweep.trial import compose_train

    cfg = compose_train([f"model={name}", *SIZES[size]])
    d = cfg.dataset
    W, H = tuple(d.image_size) if "image_size" in d else (d.world.width, d.world.height)
    model = build_model(cfg).to(device).eval()
    image = torch.rand(1, 3, H, W, device=device)
    K = intrinsics_from_hfov(64.0, W, H).to(device)[None]
    T = CameraMount(height=1.5).T_bev_cam().to(device)[None]
    sync = torch.cuda.synchronize if device == "cuda" else (lambda: None)
    with torch.inference_mode():
        if device == "cuda":
            model(image, K, T)
            sync()
            peak = torch.cuda.max_memory_allocated() / 2**20
        else:  # the first call: later ones reuse memory the allocator kept
            peak = peak_rss_rise(lambda: model(image, K, T))
        t = timed(lambda: model(image, K, T), repeats=5, warmup=1, sync=sync)
    return {
        "latency_s": t,
        "peak_mib": peak,
        "params_m": sum(p.numel() for p in model.parameters()) / 1e6,
        "input": f"{W}x{H} -> {model.grid.shape[0]}x{model.grid.shape[1]}",
        "backbone": cfg.model.encoder.backbone,
    }


def bench_models(device: str) -> dict:
    out = {}
    for name in MODELS:
        for size in SIZES:
            r = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "bevlab.bench",
                    "--device",
                    device,
                    "--one-model",
                    f"{name}:{size}",
                ],
                capture_output=True,
                text=True,
                check=False,
            )
            if r.returncode:
                raise RuntimeError(f"benchmark of model={name} at {size}: {r.stderr[-2000:]}")
            for k, v in json.loads(r.stdout.strip().splitlines()[-1]).items():
                out[f"model/{name}/{size}/{k}"] = v
            print(f"model {name} {size}: {out[f'model/{name}/{size}/latency_s']:.3f} s", flush=True)
    return out


def model_table(res: dict) -> list[str]:
    lines = [
        "",
        "| model | size | input -> BEV | backbone | params (M) | latency b=1 (s) | forward peak (MiB) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in MODELS:
        for size in SIZES:
            r = {
                k.split("/")[-1]: v for k, v in res.items() if k.startswith(f"model/{name}/{size}/")
            }
            lines.append(
                f"| {name} | {size} | {r['input']} | {r['backbone']} | {r['params_m']:.1f} "
                f"| {r['latency_s']:.3f} | {r['peak_mib']:.0f} |"
            )
    return lines


def utilisation_table(res: dict) -> list[str]:
    """The step's phases against this machine's peaks, per variant, and the scheduling."""
    peaks = (
        f"peaks here: matmul fp32 {res['peak/matmul_fp32_gflops']:.0f}, bf16 "
        f"{res['peak/matmul_bf16_gflops']:.0f} GFLOP/s; 3x3 conv fp32 "
        f"{res['peak/conv_fp32_gflops']:.0f}, bf16 {res['peak/conv_bf16_gflops']:.0f} GFLOP/s; "
        f"copy {res['peak/copy_gbps']:.1f} GB/s"
    )
    cpu = f" on {res['cpu/model']} ({res['cpu/flags']})" if "cpu/model" in res else ""
    lines = [
        "",
        f"Training step of the default job (quick) by phase{cpu}; {peaks}. FLOPs: forward "
        f"{res['util/forward_gflop']:.1f}, backward {res['util/backward_gflop']:.1f} GFLOP; "
        f"the optimiser moves {res['util/optimizer_mbytes']:.0f} MB.",
        "",
        "| variant | forward s (of fp32 / bf16 peak) | backward s (of fp32 / bf16 peak) "
        "| optimiser s (of copy bandwidth) | step s | step / fp32 | step of bf16 peak |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in UTILISATION_VARIANTS:
        u = {k.split("/")[-1]: v for k, v in res.items() if k.startswith(f"util/{name}/")}
        if "skipped" in u:
            lines.append(f"| {name} | {u['skipped']} | | | | | |")
            continue
        lines.append(
            f"| {name} | {u['forward_s']:.3f} ({u['forward_of_fp32_peak']:.0%} / "
            f"{u['forward_of_bf16_peak']:.0%}) | {u['backward_s']:.3f} "
            f"({u['backward_of_fp32_peak']:.0%} / {u['backward_of_bf16_peak']:.0%}) "
            f"| {u['optimizer_s']:.3f} ({u['optimizer_of_copy_bw']:.0%}) | {u['step_s']:.3f} "
            f"| {u['step_vs_fp32']:.2f}x | {u['step_of_bf16_peak']:.0%} |"
        )
    lines += [
        "",
        f"Scheduling: one run on {res['schedule/threads']} threads "
        f"{res['schedule/one_run_step_s']:.2f} s per step; two runs side by side on half the "
        f"threads each {res['schedule/pair_step_s']:.2f} s per step: matrix throughput "
        f"{res['schedule/pair_throughput_vs_one']:.2f}x of one run at a time (> 1: run two).",
    ]
    return lines


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description="bevlab benchmarks")
    p.add_argument("--device", default="cpu")
    p.add_argument("--out", default="bench/results.json")
    p.add_argument("--one-model", help="name:size, internal: one model's figures as JSON")
    p.add_argument(
        "--allocator",
        choices=("kept", "glibc"),
        default="kept",
        help="keep freed memory for reuse as training does (bevlab.allocator), or glibc's default",
    )
    p.add_argument("--step-only", action="store_true", help="internal: step_figures as JSON")
    p.add_argument("--step-time", type=int, help="internal: the step's seconds on N threads")
    p.add_argument(
        "--only",
        choices=("utilisation",),
        help="only the utilisation figures (peaks, the step's phases, scheduling)",
    )
    a = p.parse_args(argv)
    if a.device == "cuda" and not torch.cuda.is_available():
        raise SystemExit("--device cuda: no CUDA device is available on this machine")
    if a.allocator == "kept":
        keep_freed_memory()
    if a.step_only:
        sync = torch.cuda.synchronize if a.device == "cuda" else (lambda: None)
        print(json.dumps(step_figures(a.device, sync)))
        return
    if a.step_time:
        print(step_time(a.device, a.step_time))
        return
    if a.one_model:
        name, size = a.one_model.split(":")
        print(json.dumps(bench_one_model(name, size, a.device)))
        return
    sync = torch.cuda.synchronize if a.device == "cuda" else (lambda: None)
    res = machine_load()
    res |= {
        "device": torch.cuda.get_device_name()
        if a.device == "cuda"
        else platform.processor() or platform.machine(),
        "threads": torch.get_num_threads(),
        "allocator": a.allocator,
    }
    out = Path(a.out)
    if a.only == "utilisation":
        res.update(bench_utilisation(a.device, sync))
        res.update(bench_scheduling(a.device))
        out = out.with_name(f"{out.stem}_utilisation{out.suffix}")
        atomic_write_bytes(out, json.dumps(res, indent=1).encode())
        lines = utilisation_table(res)
        atomic_write_bytes(out.with_suffix(".md"), ("\n".join(lines) + "\n").encode())
        print("\n".join(lines))
        return
    res.update(bench_world())
    torch.set_num_threads(res["threads"])
    res.update(bench_depth_renderer(a.device, sync))
    res.update(bench_lifting(a.device, sync))
    res.update(bench_scaling(a.device, sync))
    res.update(bench_training_step(a.device))
    res.update(bench_volumetric_step(a.device, sync))
    res.update(bench_step_options(a.device, sync))
    if a.allocator == "kept":
        res.update(bench_allocator(a.device))
    res.update(bench_train_memory())
    res.update(bench_models(a.device))
    res.update(bench_utilisation(a.device, sync))
    res.update(bench_scheduling(a.device))
    atomic_write_bytes(out, json.dumps(res, indent=1).encode())

    def option(name: str) -> str:
        if f"options/{name}_vs_fp32" not in res:
            return f"failed: {res[f'options/{name}_error']}"
        return (
            f"{res[f'options/{name}_vs_fp32']:.2f}x ({res[f'options/{name}_step_s']:.2f} vs "
            f"{res['options/fp32_step_s']:.2f} s; first step {res[f'options/{name}_first_step_s']:.0f} s)"
        )

    lines = [
        "| figure | value | target |",
        "|---|---|---|",
        f"| world frames/s (1 thread, 192x96, 64x64 BEV) | {res['world/frames_per_s']:.1f} | >= 25 |",
        f"| depth renderer throughput / bare grid_sample of as many points | {res['render/throughput_vs_grid_sample']:.2f} | >= 0.8 |",
        f"| depth renderer / bare grid_sample of every pixel ({res['render/valid_fraction']:.0%} valid) | {res['render/throughput_vs_every_pixel']:.2f} | |",
        f"| object-aware depth renderer (17 % object pixels, max of 4 points) / depth renderer | {res['render/objects_vs_depth']:.2f}x | |",
        f"| lifting cost / bare grid_sample | {res['lifting/cost_vs_grid_sample']:.2f} | <= 1.1 |",
        f"| training step (default job, quick) | {res['step/step_s']:.3f} s | |",
        f"| data wait / step ({res['data/num_workers']} worker) | {res['step/data_share']:.1%} | <= 5 % |",
        f"| render+loss / step | {res['step/render_loss_share']:.1%} | <= 10 % |",
        f"| forward / backward+optimiser | {res['step/forward_s']:.3f} / {res['step/backward_optimizer_s']:.3f} s | |",
        f"| dataloader samples/s (cached, {res['data/num_workers']} worker) | {res['data/samples_per_s']:.0f} | |",
        f"| peak RSS of bevlab-train (30 steps) | {res['train/peak_rss_mib']:.0f} MiB | <= 4096 MiB |",
        f"| render+loss, 8 vs 1 target frames, per frame | {res['scaling/frames_vs_linear']:.2f}x linear ({res['scaling/frames_slope_s_per_frame'] * 1000:.1f} ms/frame) | <= 1.2 |",
        f"| render+loss, 4x pixels, per pixel | {res['scaling/pixels_vs_linear']:.2f}x linear | <= 1.2 |",
        f"| volumetric, 64 vs 16 samples, per sample | {res['scaling/volumetric_vs_linear']:.2f}x linear ({res['scaling/volumetric_slope_s_per_sample'] * 1000:.1f} ms/sample) | <= 1.2 |",
        f"| RendBEV step, volumetric (field, m=32) / depth-based | {res['volstep/volumetric_32_vs_depth']:.1f}x ({res['volstep/volumetric_32_s']:.2f} vs {res['volstep/depth_s']:.2f} s; memory {res['volstep/volumetric_32_mib']:.0f} vs {res['volstep/depth_mib']:.0f} MiB) | thesis: about 8x |",
        f"| RendBEV step, volumetric (field, m=64) / depth-based | {res['volstep/volumetric_64_vs_depth']:.1f}x ({res['volstep/volumetric_64_s']:.2f} s; memory {res['volstep/volumetric_64_mib']:.0f} MiB) | |",
        f"| training step, loss terms eager / compiled (loss.compile=false; default true) | {option('eager_loss')} | > 1: compiling helps |",
        f"| training step, bf16 autocast / fp32 (trainer.precision=bf16-mixed) | {option('bf16')} | < 1: it helps |",
        f"| training step, network compiled / eager (model.compile=true) | {option('compiled')} | < 1: it helps |",
    ]
    if "glibc/step_s" in res:
        lines += [
            f"| training step, freed memory kept / glibc's default (trainer.keep_freed_memory) | {res['step/step_s'] / res['glibc/step_s']:.2f}x ({res['step/step_s']:.2f} vs {res['glibc/step_s']:.2f} s; render+loss {res['step/render_loss_s']:.3f} vs {res['glibc/render_loss_s']:.3f} s) | < 1: it helps |",
            f"| render+loss, 8 vs 1 target frames, per frame, glibc's default allocator | {res['glibc/frames_8_s'] / res['glibc/frames_1_s'] / 8:.2f}x linear | |",
        ]
    if res["machine/busy"]:
        lines.insert(
            0, f"**Busy machine** (1-minute load {res['machine/load_1min']:.1f}): not comparable.\n"
        )
    lines += model_table(res)
    lines += utilisation_table(res)
    atomic_write_bytes(out.with_suffix(".md"), ("\n".join(lines) + "\n").encode())
    print("\n".join(lines))


if __name__ == "__main__":
    main()
