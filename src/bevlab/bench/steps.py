"""Training-step benchmarks: the default job's step by phase and its data loading, the
volumetric step, the step's options (eager loss, bf16, compiled network), glibc's
allocator against the kept one, and the peak memory of a short ``bevlab-train``."""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch

from bevlab.bench.kernels import (
    quick_render_sizes,
    render_loss_cost,
)
from bevlab.bench.timing import peak_rss_rise, timed


def bench_training_step(device: str, steps: int = 30) -> dict:
    """The default job's training step, split (StepTimer, after 5 warm-up steps), and the
    dataloader's samples/s on the cached dataset; no checkpoints, no evaluation."""
    import tempfile

    import lightning as L

    from bevlab.jobs import build_job, estimate_class_weights
    from bevlab.lit.callbacks import StepTimer
    from bevlab.sweep.trial import compose_train

    cfg = compose_train(["profile=quick", f"trainer.max_steps={steps}"])
    job = build_job(cfg, "rendbev")
    dm = job.datamodule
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
    task = job.bev_task
    with tempfile.TemporaryDirectory() as tmp:
        estimate_class_weights(job, Path(tmp))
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

    from bevlab.jobs import build_job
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
            job = build_job(cfg, "rendbev")
            batch = first_batch(job, device)
            task = job.bev_task.to(device).train()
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
    from bevlab.jobs import build_job
    from bevlab.sweep.trial import compose_train

    batch = first_batch(build_job(compose_train(["profile=quick"]), "rendbev"), device)

    def stepper(overrides: list[str], bf16: bool = False):
        task = build_job(compose_train(["profile=quick", *overrides]), "rendbev").bev_task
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


def first_batch(job, device: str) -> dict:
    """The first training batch of ``job``'s datamodule, on ``device``."""
    dm = job.datamodule
    dm.prepare_data()
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    return {k: v.to(device) if torch.is_tensor(v) else v for k, v in batch.items()}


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
