"""Model benchmarks: parameters, inference latency at batch 1 and peak memory of every
model of ``conf/model`` at the quick and full sizes, each in a fresh process."""

from __future__ import annotations

import json
import subprocess
import sys

import torch

from bevlab.bench.timing import peak_rss_rise, timed
from bevlab.geometry import CameraMount, intrinsics_from_hfov

MODELS = ("simple_bev", "skyeye", "lss")


SIZES = {"quick": ["profile=quick"], "full": ["profile=full", "dataset=nuscenes"]}


def bench_one_model(name: str, size: str, device: str) -> dict:
    """Latency (s, batch 1, inference) and peak memory (MiB) of one model; meant to run
    alone in its process (``--one-model name:size``). On CPU the memory is the highest
    rise of the resident set during the first inference (activations and workspace;
    ``peak_rss_rise``); on CUDA the peak allocated then (weights included)."""
    from bevlab.data.label_space import LabelSpace
    from bevlab.jobs.build import build_model
    from bevlab.sweep.trial import compose_train

    cfg = compose_train([f"model={name}", *SIZES[size]])
    d = cfg.dataset
    W, H = tuple(d.image_size) if "image_size" in d else (d.world.width, d.world.height)
    model = build_model(cfg.model, LabelSpace.of(d)).to(device).eval()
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
