"""What a training step could run at on this machine, and how close it gets.

``machine_peaks`` measures this machine's throughput for the kernels that dominate a BEV
network's step: a large matmul and a 3x3 convolution, in fp32 and bf16, on the threads
the process has; and a copy's memory bandwidth (what the optimiser's elementwise update
is bound by). ``step_phases`` times and counts one training step in its three phases:
the forward (network, rendering and loss), the backward, the optimiser. FLOPs are
``torch.utils.flop_counter.FlopCounterMode``'s: matmuls and convolutions (what the
peaks measure); elementwise work, ``grid_sample`` and the optimiser count zero, so
the optimiser is rated by bytes moved against the copy bandwidth instead.
"""

from __future__ import annotations

import statistics
import time
from contextlib import nullcontext

import torch
import torch.nn.functional as F
from torch.utils.flop_counter import FlopCounterMode

PHASES = ("forward", "backward", "optimizer")


def median_time(fn, repeats: int = 5, warmup: int = 1, sync=lambda: None) -> float:
    """Median wall time (s) of ``fn()`` after ``warmup`` calls."""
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


def count_flops(fn) -> int:
    """FLOPs of ``fn()`` as ``FlopCounterMode`` counts them (matmul, convolution, ...)."""
    with FlopCounterMode(display=False) as counter:
        fn()
    return counter.get_total_flops()


def cpu_features() -> dict[str, str]:
    """The CPU's model name and the vector extensions that decide its bf16 speed
    (``avx512f``, ``avx512_bf16``, ``amx_bf16``; Linux' ``/proc/cpuinfo``)."""
    try:
        info = open("/proc/cpuinfo").read()
    except OSError:
        return {}
    model = next(
        (ln.split(":", 1)[1].strip() for ln in info.splitlines() if "model name" in ln), ""
    )
    flags = set(
        next(
            (ln.split(":", 1)[1].split() for ln in info.splitlines() if ln.startswith("flags")), []
        )
    )
    wanted = ("avx2", "avx512f", "avx512_bf16", "amx_bf16")
    return {"cpu/model": model, "cpu/flags": " ".join(f for f in wanted if f in flags) or "none"}


def machine_peaks(device: str, sync=lambda: None) -> dict[str, float]:
    """GFLOP/s of a 1024^3 matmul and of a 3x3 convolution (batch 8, 64 -> 64 channels,
    48 x 48, channels-last, as oneDNN runs it fastest) in fp32 and bf16, and the memory
    bandwidth (GB/s, read + write) of copying 256 MiB: ``peak/<kernel>_<dtype>_gflops``,
    ``peak/copy_gbps``. (Sizes where a CPU without native bf16, which emulates it at
    under 1 GFLOP/s, still finishes in seconds.)"""
    out = {}
    n, hw = 1024, 48
    for name, dtype in (("fp32", torch.float32), ("bf16", torch.bfloat16)):
        a = torch.randn(n, n, device=device, dtype=dtype)
        b = torch.randn(n, n, device=device, dtype=dtype)
        t = median_time(lambda a=a, b=b: a @ b, repeats=3, sync=sync)
        out[f"peak/matmul_{name}_gflops"] = 2 * n**3 / t / 1e9
        x = torch.randn(8, 64, hw, hw, device=device, dtype=dtype)
        x = x.to(memory_format=torch.channels_last)
        w = torch.randn(64, 64, 3, 3, device=device, dtype=dtype)
        w = w.to(memory_format=torch.channels_last)
        t = median_time(lambda x=x, w=w: F.conv2d(x, w, padding=1), repeats=3, sync=sync)
        out[f"peak/conv_{name}_gflops"] = 2 * 8 * 64 * 64 * 9 * hw * hw / t / 1e9
    src = torch.empty(2**26, device=device)  # 256 MiB of fp32
    dst = torch.empty_like(src)
    t = median_time(lambda: dst.copy_(src), sync=sync)
    out["peak/copy_gbps"] = 2 * src.numel() * 4 / t / 1e9
    return out


def step_phases(task, batch: dict, optimizer, bf16: bool = False, sync=lambda: None):
    """The three phases of one training step as callables sharing state: ``forward()``
    (``task.training_step``: network, rendering, loss; under bf16 autocast if asked),
    ``backward()`` of the loss the last forward returned, ``optimizer()`` (step and
    zero_grad)."""
    device = batch["image"].device.type
    state = {}

    def forward():
        ctx = torch.autocast(device, dtype=torch.bfloat16) if bf16 else nullcontext()
        with ctx:
            state["loss"] = task.training_step(batch, 0)
        sync()

    def backward():
        state.pop("loss").backward()
        sync()

    def optimizer_step():
        optimizer.step()
        optimizer.zero_grad(set_to_none=False)
        sync()

    return {"forward": forward, "backward": backward, "optimizer": optimizer_step}


def time_phases(phases: dict, repeats: int = 5, warmup: int = 1) -> dict[str, float]:
    """Median seconds of each phase over ``repeats`` whole steps (after ``warmup``)."""
    times = {p: [] for p in PHASES}
    for i in range(warmup + repeats):
        for p in PHASES:
            t = time.perf_counter()
            phases[p]()
            if i >= warmup:
                times[p].append(time.perf_counter() - t)
    return {p: statistics.median(ts) for p, ts in times.items()}


def count_phases(phases: dict) -> dict[str, int]:
    """FLOPs of each phase of one step (the optimiser's count zero: elementwise)."""
    return {p: count_flops(phases[p]) for p in PHASES}


def optimizer_bytes(optimizer) -> int:
    """Bytes AdamW moves per step: it reads parameter, gradient and both moments and
    writes the parameter and both moments (7 tensors the size of the parameters)."""
    n = sum(p.numel() * p.element_size() for g in optimizer.param_groups for p in g["params"])
    return 7 * n
