"""Benchmarks: ``python -m bevlab.bench [--device cpu|cuda] [--out bench/results.json]``.

Each figure is the median of repeated runs after warm-up; ratios are measured in the same
run (these machines are noisy). Figures so far:
    * world: full frames per second (RGB, depth, PV semantics, pseudolabels, predicted
      depth, BEV ground truth and mask) at 192x96 px and a 64x64 BEV, one thread;
    * depth renderer vs a bare ``grid_sample`` of the same points and channels
      (throughput ratio, forward + backward);
    * Simple-BEV lifting vs a bare 4-D ``grid_sample`` on precomputed coordinates;
    * every model of ``conf/model``: parameters, inference latency at batch 1 and peak
      memory at the ``quick`` sizes (synthetic nuScenes-like world, CPU widths) and the
      ``full`` sizes (nuScenes as in the thesis: 896x448 px, 200x196 BEV, the papers'
      backbones and widths), each in a fresh process so that peaks do not mix.
The training-step split and scaling slopes are not built yet.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch
import torch.nn.functional as F

from bevlab.data.encodings import atomic_write_bytes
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

    grid = BEVGrid(x=(1.0, 33.0), y=(16.0, -16.0), resolution=0.5)
    B, S, H, W, C = 8, 8, 96, 192, 14
    K = intrinsics_from_hfov(70.0, W, H).to(device).expand(B, S, 3, 3)
    T_bev_cam = CameraMount(height=1.5).T_bev_cam().to(device).expand(B, 4, 4)
    T = torch.eye(4, device=device).expand(B, S, 4, 4)
    depth = torch.rand(B, S, H, W, device=device) * 30 + 2
    bev = torch.randn(B, C, *grid.shape, device=device, requires_grad=True)
    r = DepthRenderer(grid)

    def ours():
        out, _ = r(bev, depth, K, T, T_bev_cam)
        out.sum().backward()

    coords = torch.rand(B, 1, S * H * W, 2, device=device) * 2 - 1

    def bare():
        F.grid_sample(bev, coords, align_corners=False).sum().backward()

    t_ours, t_bare = timed(ours, sync=sync), timed(bare, sync=sync)
    return {
        "render/depth_s": t_ours,
        "render/bare_grid_sample_s": t_bare,
        "render/throughput_vs_grid_sample": t_bare / t_ours,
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


def rss_mib() -> float:
    """Current resident set size of this process (MiB), from /proc (Linux)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def peak_rss_rise(fn, interval: float = 0.001) -> float:
    """The highest rise (MiB) of the resident set over its value before ``fn()``, polled
    every ``interval`` seconds by a thread while ``fn`` runs (torch ops release the GIL)."""
    import gc
    import threading

    gc.collect()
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
    from hydra.utils import instantiate

    from bevlab.run import bev_grid
    from bevlab.sweep.trial import compose_train

    cfg = compose_train([f"model={name}", *SIZES[size]])
    grid = bev_grid(cfg)
    d = cfg.dataset
    W, H = tuple(d.image_size) if "image_size" in d else (d.world.width, d.world.height)
    model = instantiate(cfg.model, _partial_=True)(grid=grid, num_classes=len(d.class_names))
    model = model.to(device).eval()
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
        "input": f"{W}x{H} -> {grid.shape[0]}x{grid.shape[1]}",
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


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description="bevlab benchmarks")
    p.add_argument("--device", default="cpu")
    p.add_argument("--out", default="bench/results.json")
    p.add_argument("--one-model", help="name:size, internal: one model's figures as JSON")
    a = p.parse_args(argv)
    if a.device == "cuda" and not torch.cuda.is_available():
        raise SystemExit("--device cuda: no CUDA device is available on this machine")
    if a.one_model:
        name, size = a.one_model.split(":")
        print(json.dumps(bench_one_model(name, size, a.device)))
        return
    sync = torch.cuda.synchronize if a.device == "cuda" else (lambda: None)
    res = {
        "device": torch.cuda.get_device_name()
        if a.device == "cuda"
        else platform.processor() or platform.machine(),
        "threads": torch.get_num_threads(),
    }
    res.update(bench_world())
    torch.set_num_threads(res["threads"])
    res.update(bench_depth_renderer(a.device, sync))
    res.update(bench_lifting(a.device, sync))
    res.update(bench_models(a.device))
    out = Path(a.out)
    atomic_write_bytes(out, json.dumps(res, indent=1).encode())
    lines = [
        "| figure | value | target |",
        "|---|---|---|",
        f"| world frames/s (1 thread, 192x96, 64x64 BEV) | {res['world/frames_per_s']:.1f} | >= 25 |",
        f"| depth renderer throughput / bare grid_sample | {res['render/throughput_vs_grid_sample']:.2f} | >= 0.8 |",
        f"| lifting cost / bare grid_sample | {res['lifting/cost_vs_grid_sample']:.2f} | <= 1.1 |",
    ]
    lines += model_table(res)
    atomic_write_bytes(out.with_suffix(".md"), ("\n".join(lines) + "\n").encode())
    print("\n".join(lines))


if __name__ == "__main__":
    main()
