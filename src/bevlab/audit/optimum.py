"""The loss optimum: free BEV logits fitted to the training loss of fixed samples.

What a perfect learner of the rendering loss would predict, without any network: one
(C, Hb, Wb) tensor of logits per sample, optimised with Adam on the task's weighted loss
terms over the samples' rendered target pixels (``RenderingSupervision.supervised_pixels``),
then scored against the BEV labels like a model.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from bevlab.lit.supervision import RenderingSupervision
from bevlab.losses.weighted import LossTerms


def fit_free_logits(
    supervision: RenderingSupervision,
    loss_terms: LossTerms,
    batches: list[dict],
    shape: tuple[int, int, int],
    steps: int,
    lr: float,
    on_step: Callable[[int, float], None] | None = None,
) -> list[torch.Tensor]:
    """Logits (B_i, C, Hb, Wb) per batch, from zeros, after ``steps`` full-batch Adam steps
    (learning rate ``lr``) on the mean over samples of the weighted loss terms
    (``LossTerms.total``); ``on_step(step, loss)`` after each step."""
    n = sum(len(b["meta"]) for b in batches)
    ref = batches[0]["image"]
    logits = [
        torch.zeros(len(b["meta"]), *shape, device=ref.device, dtype=ref.dtype, requires_grad=True)
        for b in batches
    ]
    opt = torch.optim.Adam(logits, lr=lr)
    with torch.enable_grad():
        for step in range(steps):
            opt.zero_grad(set_to_none=True)
            total = 0.0
            for batch, p in zip(batches, logits):
                px, target, valid = supervision.supervised_pixels(batch, p)
                terms = loss_terms.evaluate(px.values[None], target, valid)
                loss = loss_terms.total(terms) * (len(batch["meta"]) / n)
                loss.backward()
                total += loss.detach()
            opt.step()
            if on_step is not None:
                on_step(step, float(total))
    return [p.detach() for p in logits]
