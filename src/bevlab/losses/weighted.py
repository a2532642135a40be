"""LossTerms: a job's named loss terms (``loss.terms``) with their weights, the one object the
task, the class-weight estimate and the audit's loss optimum share."""

from __future__ import annotations

import torch
from torch import nn


class LossTerms(nn.ModuleDict):
    """Named terms, each ``term(pred, target, valid) -> scalar``, and their weights
    (``loss.terms.<name>.weight``; 1 where unset). Their buffers (class weights) are the
    task's state under ``loss_terms.<name>``."""

    def __init__(self, terms: dict[str, nn.Module], weights: dict[str, float] | None = None):
        super().__init__(terms)
        self.weights = {name: float(w) for name, w in (weights or {}).items()}

    def evaluate(
        self, pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """Each term's value on ``pred`` against ``target`` where ``valid``."""
        return {name: term(pred, target, valid) for name, term in self.items()}

    def total(
        self, values: dict[str, torch.Tensor], extra: dict[str, float] | None = None
    ) -> torch.Tensor:
        """The weighted sum of named values, in their order: the terms' weights, then
        ``extra``'s (e.g. the flow prior's), 1 for a name without a weight."""
        weights = self.weights | (extra or {})
        total = sum(weights.get(n, 1.0) * v for n, v in values.items())
        assert isinstance(total, torch.Tensor), "no loss term"
        return total
