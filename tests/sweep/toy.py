"""A deterministic toy runner for driving the sweep worker in tests (no training).

Each call appends ``<x> <pid>`` to the file named by ``$TOY_LOG`` (so tests can count how
often a configuration ran), then reports ``steps`` intermediate values
``(10 - trial.number) * (step + 1)``: later trials are worse, so a median pruner must
prune them. ``$TOY_SLEEP`` seconds pass between steps.
"""

import os
import time

import optuna


def runner(trial: optuna.Trial, overrides: list[str], monitor: str | None) -> dict:
    x = float(next(o.split("=", 1)[1] for o in overrides if o.startswith("x=")))
    with open(os.environ["TOY_LOG"], "a") as f:
        f.write(f"{x} {os.getpid()}\n")
    value = 0.0
    for step in range(4):
        time.sleep(float(os.environ.get("TOY_SLEEP", "0")))
        value = (10 - trial.number) * (step + 1) + 0.01 * x
        if monitor:
            trial.report(value, step)
            if trial.should_prune():
                raise optuna.TrialPruned(f"pruned at step {step}")
    return {"score": value, "x": x}
