"""The optimisation of every bevlab task: an optimiser and a learning-rate schedule given as
partials (``optim.optimizer``, ``optim.scheduler``: Hydra ``_partial_`` configs); the
default is AdamW with 10 % linear warm-up and cosine decay to 0 (``warmup_cosine``);
``warmup_stable_decay`` is the warm-up / constant / cool-down schedule of Hägele et al.
(2024, "Scaling Laws and Compute-Optimal Training Beyond Fixed Training Durations")."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterable

import torch

OptimiserFactory = Callable[[list[torch.nn.Parameter]], torch.optim.Optimizer]
SchedulerFactory = Callable[..., torch.optim.lr_scheduler.LRScheduler]


def warmup_cosine(
    optimizer: torch.optim.Optimizer, total_steps: int, warmup_fraction: float = 0.1
) -> torch.optim.lr_scheduler.LambdaLR:
    """Linear warm-up from 4 % over ``warmup_fraction`` of ``total_steps``, then cosine
    decay to 0 at ``total_steps`` (stepped every optimiser step).

    A LambdaLR keeps no step count of its own in its state, so a run resumed with a
    longer ``max_steps`` continues on the longer schedule."""
    if not 0 <= warmup_fraction < 1:
        raise ValueError(
            f"optim.scheduler.warmup_fraction: expected a value in [0, 1), got {warmup_fraction}"
        )
    total = max(2, total_steps)
    warm = max(1, int(warmup_fraction * total))

    def one_cycle(step: int) -> float:
        if step < warm:
            return 0.04 + 0.96 * step / warm
        return 0.5 * (1 + math.cos(math.pi * min(1.0, (step - warm) / max(1, total - warm))))

    return torch.optim.lr_scheduler.LambdaLR(optimizer, one_cycle)


def cooldown_start(total_steps: int, decay_fraction: float) -> int:
    """The step where a ``total_steps`` warm-up / stable / cool-down run starts cooling
    down: ``total_steps`` minus ``decay_fraction`` of it (at least one step)."""
    total = max(2, total_steps)
    return total - max(1, int(decay_fraction * total))


def warmup_stable_decay(
    optimizer: torch.optim.Optimizer,
    total_steps: int,
    warmup_fraction: float = 0.05,
    decay_fraction: float = 0.2,
    warmup_steps: int | None = None,
) -> torch.optim.lr_scheduler.LambdaLR:
    """Linear warm-up from 4 % over ``warmup_fraction`` of ``total_steps`` (or over
    ``warmup_steps`` steps, whatever the budget, when set), the peak rate until the last
    ``decay_fraction`` of the steps (``cooldown_start``), then a (1 - sqrt) cool-down to 0
    at ``total_steps`` (Hägele et al. 2024: a 20 % cool-down of this shape matched a cosine
    schedule of the same length). With ``warmup_steps`` a run is the same at every budget
    until its cool-down: where shorter budgets branch off (``bevlab.jobs.branches``).

    ``optim.scheduler._target_=bevlab.lit.schedule.warmup_stable_decay`` (and
    ``+optim.scheduler.decay_fraction=...``), or ``+recipe=wsd`` / ``+recipe=wsd_steps``."""
    if not 0 <= warmup_fraction < 1 or not 0 < decay_fraction <= 1 - warmup_fraction:
        raise ValueError(
            "optim.scheduler: expected 0 <= warmup_fraction < 1 and 0 < decay_fraction <= "
            f"1 - warmup_fraction, got {warmup_fraction} and {decay_fraction}"
        )
    total = max(2, total_steps)
    start = cooldown_start(total, decay_fraction)
    warm = max(1, int(warmup_fraction * total)) if warmup_steps is None else int(warmup_steps)
    if warmup_steps is not None and not 0 < warm <= start:
        raise ValueError(
            f"optim.scheduler.warmup_steps: expected 1 .. {start} (the cool-down of a "
            f"{total}-step run starts at step {start}), got {warmup_steps}"
        )
    decay = total - start

    def wsd(step: int) -> float:
        if step < warm:
            return 0.04 + 0.96 * step / warm
        if step < start:
            return 1.0
        return 1.0 - math.sqrt(min(1.0, (step - start) / decay))

    return torch.optim.lr_scheduler.LambdaLR(optimizer, wsd)


def default_optimiser(lr: float = 2e-3, weight_decay: float = 1e-4) -> OptimiserFactory:
    """AdamW as a partial (what ``conf/train.yaml``'s ``optim.optimizer`` builds)."""
    return functools.partial(torch.optim.AdamW, lr=lr, weight_decay=weight_decay)


def lightning_optimisation(
    params: Iterable[torch.nn.Parameter],
    optimizer: OptimiserFactory,
    scheduler: SchedulerFactory,
    max_steps: int,
) -> dict:
    """``configure_optimizers``' return value: ``optimizer`` of the trainable ``params``,
    ``scheduler(optimizer, total_steps=max_steps)`` stepped every step."""
    opt = optimizer([p for p in params if p.requires_grad])
    sched = scheduler(opt, total_steps=max_steps)
    return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}
