"""The training step against this machine's peaks (``bevlab.utilisation``), per variant
(fp32, bf16 autocast, channels-last), and the scheduling figure: one run on all threads
against two side by side."""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

import torch

from bevlab.bench.steps import first_batch
from bevlab.bench.timing import timed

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
    from bevlab.jobs import build_job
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
    batch = first_batch(build_job(cfg, "rendbev"), device)
    phases, opt_bytes = {}, 0
    for name, (bf16, channels_last) in UTILISATION_VARIANTS.items():
        if bf16 and not native_bf16:
            out[f"util/{name}/skipped"] = (
                f"bf16 matmul {out['peak/matmul_bf16_gflops']:.1f} GFLOP/s, below fp32's "
                f"{out['peak/matmul_fp32_gflops']:.0f}: no native bf16 here, not timed"
            )
            continue
        task = build_job(cfg, "rendbev").bev_task.to(device).train()  # seeded: the same weights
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
    from bevlab.jobs import build_job
    from bevlab.sweep.trial import compose_train
    from bevlab.utilisation import PHASES, step_phases

    torch.set_num_threads(threads)
    job = build_job(compose_train(["profile=quick"]), "rendbev")
    batch = first_batch(job, device)
    task = job.bev_task.to(device).train()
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
