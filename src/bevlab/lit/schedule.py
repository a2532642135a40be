"""The optimiser of every bevlab task: AdamW with a one-cycle learning-rate schedule."""

from __future__ import annotations

import math
from collections.abc import Iterable

import torch


def adamw_one_cycle(
    params: Iterable[torch.nn.Parameter], lr: float, weight_decay: float, max_steps: int
) -> dict:
    """AdamW with 10 % linear warm-up and cosine decay to 0 at ``max_steps``, as Lightning's
    ``configure_optimizers`` return value (stepped every optimiser step).

    A LambdaLR keeps no step count of its own in its state, so a run resumed with a
    longer ``max_steps`` continues on the longer schedule."""
    opt = torch.optim.AdamW(
        [p for p in params if p.requires_grad], lr=lr, weight_decay=weight_decay
    )
    total = max(2, max_steps)
    warm = max(1, int(0.1 * total))

    def one_cycle(step: int) -> float:
        if step < warm:
            return 0.04 + 0.96 * step / warm
        return 0.5 * (1 + math.cos(math.pi * min(1.0, (step - warm) / max(1, total - warm))))

    sched = torch.optim.lr_scheduler.LambdaLR(opt, one_cycle)
    return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}
