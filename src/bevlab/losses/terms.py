"""Loss terms on masked predictions: balanced BCE, weighted CE, dice; and weight estimation.

Every term takes predictions (B, C, *spatial) logits, targets (B, C, *spatial) bool
(multilabel) or (B, *spatial) long ids (multiclass, ``ignore_index`` ignored) and a valid
mask (B, *spatial), or for multilabel terms a mask per class (B, C, *spatial); invalid
elements never contribute. Each returns a scalar.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def count_multilabel(
    targets: torch.Tensor, valid: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Positives and negatives per class (C,) of multilabel targets (B, C, ...) under valid
    (B, ...) or a valid mask per class (B, C, ...)."""
    v = valid if valid.dim() == targets.dim() else valid.unsqueeze(1)
    pos = (targets & v).transpose(0, 1).flatten(1).sum(1).double()
    neg = (~targets & v).transpose(0, 1).flatten(1).sum(1).double()
    return pos, neg


def count_multiclass(targets: torch.Tensor, valid: torch.Tensor, num_classes: int) -> torch.Tensor:
    """Counts per class (C,) of valid multiclass ids."""
    t = targets[valid & (targets < num_classes)]
    return torch.bincount(t.flatten(), minlength=num_classes).double()


def class_valid(valid: torch.Tensor, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """A valid mask (B, *spatial) or (B, C, *spatial) as a float mask that broadcasts to
    ``like`` (B, C, *spatial), kept at its own size (a shared mask is not copied per
    class), and the number of valid elements of ``like`` it stands for."""
    if valid.dim() == like.dim():
        v = valid.to(like.dtype)
        return v, v.sum()
    v = valid.unsqueeze(1).to(like.dtype)
    return v, v.sum() * like.shape[1]


class BalancedBCE(nn.Module):
    """BCEWithLogits with ``pos_weight = sqrt(#neg / #pos)`` per class (estimated before fit
    with ``set_counts``; 1 until then), averaged over valid elements and classes."""

    name = "bce"
    multilabel = True  # the label kind it takes (checked against the dataset's)

    def __init__(self, num_classes: int):
        super().__init__()
        self.register_buffer("pos_weight", torch.ones(num_classes))

    def set_counts(self, pos: torch.Tensor, neg: torch.Tensor) -> None:
        self.pos_weight.copy_((neg / pos.clamp(min=1)).sqrt().clamp(max=100.0).float())

    def forward(
        self, logits: torch.Tensor, targets: torch.Tensor, valid: torch.Tensor
    ) -> torch.Tensor:
        C = logits.shape[1]
        shape = (1, C) + (1,) * (logits.dim() - 2)
        v, n = class_valid(valid, logits)
        # the mask as BCE's weight and a summed reduction: one fused pass, no loss map
        loss = F.binary_cross_entropy_with_logits(
            logits,
            targets.to(logits.dtype),
            weight=v,
            pos_weight=self.pos_weight.view(shape),
            reduction="sum",
        )
        return loss / n.clamp(min=1.0)


class WeightedCE(nn.Module):
    """Cross entropy with class weights (e.g. SkyEye's for KITTI-360) and an ignore index."""

    name = "ce"
    multilabel = False

    def __init__(
        self,
        num_classes: int,
        class_weights: list[float] | None = None,
        ignore_index: int = 255,
        estimate_weights: bool = False,
    ):
        super().__init__()
        self.estimate_weights = estimate_weights and class_weights is None
        if class_weights is not None and len(class_weights) != num_classes:
            raise ValueError(
                f"loss.class_weights: expected {num_classes} weights, got {len(class_weights)}"
            )
        w = (
            torch.tensor(class_weights, dtype=torch.float)
            if class_weights is not None
            else torch.ones(num_classes)
        )
        self.register_buffer("weight", w)
        self.ignore_index = ignore_index

    def set_counts(self, counts: torch.Tensor) -> None:
        """Inverse-sqrt-frequency weights from class counts (used when no weights are given)."""
        freq = counts / counts.sum().clamp(min=1)
        self.weight.copy_(
            (1 / freq.clamp(min=1e-4).sqrt() / (1 / freq.clamp(min=1e-4).sqrt()).mean()).float()
        )

    def forward(
        self, logits: torch.Tensor, targets: torch.Tensor, valid: torch.Tensor
    ) -> torch.Tensor:
        t = torch.where(valid, targets, torch.full_like(targets, self.ignore_index))
        # PyTorch's weighted mean, sum(w l) / sum(w), with no host synchronisation: a
        # batch with no valid pixel gives 0 (and no gradient), not 0 / 0
        labelled = t != self.ignore_index
        total = torch.where(labelled, self.weight[t.clamp(0, len(self.weight) - 1)], 0.0).sum()
        loss = F.cross_entropy(
            logits, t, weight=self.weight, ignore_index=self.ignore_index, reduction="sum"
        )
        return loss / total.clamp(min=torch.finfo(total.dtype).tiny)


class Dice(nn.Module):
    """Soft dice over classes (sigmoid for multilabel, softmax for multiclass)."""

    name = "dice"

    def __init__(self, num_classes: int, multilabel: bool, eps: float = 1.0):
        super().__init__()
        self.num_classes, self.multilabel, self.eps = num_classes, multilabel, eps

    def forward(
        self, logits: torch.Tensor, targets: torch.Tensor, valid: torch.Tensor
    ) -> torch.Tensor:
        if self.multilabel:
            p, t = logits.sigmoid(), targets.to(logits.dtype)
        else:
            p = logits.softmax(1)
            t = (
                F.one_hot(targets.clamp(max=self.num_classes - 1), self.num_classes)
                .movedim(-1, 1)
                .to(p.dtype)
            )
        v, _ = class_valid(valid, p)
        dims = [0] + list(range(2, p.dim()))
        inter = (p * t * v).sum(dims)
        denom = ((p + t) * v).sum(dims)
        return 1 - ((2 * inter + self.eps) / (denom + self.eps)).mean()
