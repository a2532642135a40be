"""The quick profile's candidate networks (``conf/net``; issue 38): FLOPs of one training
step (forward and backward, ``FlopCounterMode``), parameters, and the step's seconds
(forward with rendering and loss, backward, AdamW) on one cached batch of the default
job, timed interleaved round by round so that their ratios share the machine's state;
and each one's time to accuracy from its budget ladder (``report.ladder``: the runs
already trained in the run store or the records; nothing is trained here)."""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import torch

from bevlab.bench.steps import first_batch
from bevlab.runs import RECORDS

CANDIDATES = {  # name: training overrides on top of profile=quick (the default job)
    "reference": [],
    "c1x1": ["+net=c1x1"],
    "c1x1_c3x3": ["+net=c1x1_c3x3"],
    "c1x1_sum_ch32": ["+net=c1x1_sum_ch32"],
    # not a candidate: the network of most of the quick matrix's runs (100 of 116), timed
    # on the same batch for the matrix's plan; then its own candidates (conf/net/skyeye_*)
    "skyeye": ["model=skyeye"],
    "skyeye_refine1": ["model=skyeye", "+net=skyeye_refine1"],
    "skyeye_z4": ["model=skyeye", "+net=skyeye_z4"],
}


def bench_networks(device: str, sync, rounds: int = 5) -> dict:
    """``net/<candidate>/{forward_gflop,backward_gflop,params_m,step_s,step_vs_reference}``
    at the quick profile's batch on this process' threads."""
    from bevlab.jobs import build_job
    from bevlab.sweep.trial import compose_train
    from bevlab.utilisation import PHASES, count_phases, step_phases

    batch = None
    phases, out = {}, {}
    for name, overrides in CANDIDATES.items():
        job = build_job(compose_train(["profile=quick", *overrides]), "rendbev")
        if batch is None:
            batch = first_batch(job, device)
        task = job.bev_task.to(device).train()
        opt = torch.optim.AdamW([p for p in task.parameters() if p.requires_grad], 1e-4)
        phases[name] = step_phases(task, batch, opt, sync=sync)
        flops = count_phases(phases[name])
        for p in PHASES:  # warm-up: compiled loss terms, oneDNN primitives, moments
            phases[name][p]()
        out[f"net/{name}/forward_gflop"] = flops["forward"] / 1e9
        out[f"net/{name}/backward_gflop"] = flops["backward"] / 1e9
        out[f"net/{name}/params_m"] = sum(p.numel() for p in task.model.parameters()) / 1e6
    times: dict[str, list[float]] = {name: [] for name in phases}
    for _ in range(rounds):
        for name, ph in phases.items():
            t = time.perf_counter()
            for p in PHASES:
                ph[p]()
            sync()
            times[name].append(time.perf_counter() - t)
    for name, ts in times.items():
        out[f"net/{name}/step_s"] = statistics.median(ts)
    for name in times:
        out[f"net/{name}/step_vs_reference"] = (
            out[f"net/{name}/step_s"] / out["net/reference/step_s"]
        )
    out["net/batch_size"] = len(batch["meta"])
    out["net/threads"] = torch.get_num_threads()
    return out


def time_to_accuracy(records: Path = RECORDS) -> dict:
    """``tta/<candidate>/{steps,minutes,value,seeds}`` of each candidate's default-job
    ladder (converged value: its ``converged_rung``'s whole-val mean, points), or
    ``tta/<candidate>/status`` saying why it is not measured."""
    from bevlab.report.ladder import Ladder, n_seeds
    from bevlab.sweep.trial import compose_train

    out: dict = {}
    for name, overrides in CANDIDATES.items():
        ladder = Ladder.of(compose_train(["profile=quick", *overrides]), records=records)
        tta = ladder.time_to_accuracy()
        if tta is None:
            trained = ", ".join(f"{r.steps} ({n_seeds(len(r.seeds))})" for r in ladder.rungs)
            out[f"tta/{name}/status"] = (
                f"no converged budget yet (trained: {trained})" if trained else "not trained"
            )
            continue
        rung, value = tta
        out[f"tta/{name}/steps"] = rung.steps
        out[f"tta/{name}/minutes"] = rung.train_minutes
        out[f"tta/{name}/value"] = value
        out[f"tta/{name}/seeds"] = len(rung.seeds)
    return out
