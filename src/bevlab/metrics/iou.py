"""Masked per-class IoU with TP/FP/FN summed over the whole split (PON / SkyEye protocol).

torchmetrics' Jaccard metrics take no mask and average multilabel classes without
dropping absent ones, so the counting is done here on a ``torchmetrics.Metric`` (which
gives the distributed sync and reset semantics).
"""

from __future__ import annotations

import torch
from torchmetrics import Metric


def confusion_counts(
    logits: torch.Tensor, target: torch.Tensor, valid: torch.Tensor, multilabel: bool
) -> torch.Tensor:
    """TP, FP, FN per sample and class (B, 3, C) float64 of logits (B, C, Hb, Wb) against
    targets under valid (B, Hb, Wb): multilabel targets (B, C, Hb, Wb) bool, predictions
    sigmoid > 0.5; multiclass targets (B, Hb, Wb) ids, predictions the argmax."""
    C = logits.shape[1]
    if multilabel:
        pred = logits > 0.0
        gt = target.bool()
    else:
        pred = torch.nn.functional.one_hot(logits.argmax(1), C).movedim(-1, 1).bool()
        gt = torch.nn.functional.one_hot(target.clamp(0, C - 1), C).movedim(-1, 1).bool()
    v = valid.unsqueeze(1)
    dims = [2, 3]
    return torch.stack(
        [(pred & gt & v).sum(dims), (pred & ~gt & v).sum(dims), (~pred & gt & v).sum(dims)], 1
    ).double()


class MaskedIoU(Metric):
    """IoU per class under a valid mask.

    ``update(logits (B, C, Hb, Wb), target, valid (B, Hb, Wb))`` or ``update(counts)``; multilabel targets are
    (B, C, Hb, Wb) bool and predictions sigmoid > 0.5; multiclass targets are (B, Hb, Wb)
    ids and predictions the argmax. ``compute()`` returns ``iou`` (C,), ``miou`` (mean over
    all classes: a class never predicted nor present counts 0, the thesis' "Mean") and
    ``miou_present`` (mean over classes with ground truth, PON's).
    """

    full_state_update = False

    def __init__(self, num_classes: int, multilabel: bool):
        super().__init__()
        self.num_classes, self.multilabel = num_classes, multilabel
        for k in ("tp", "fp", "fn"):
            self.add_state(
                k, default=torch.zeros(num_classes, dtype=torch.float64), dist_reduce_fx="sum"
            )

    def update(
        self,
        logits: torch.Tensor,
        target: torch.Tensor | None = None,
        valid: torch.Tensor | None = None,
    ) -> None:
        """Add a batch: ``(logits, target, valid)``, or its counts (B, 3, C) alone (of
        ``confusion_counts``, when the caller needs them too)."""
        counts = (
            logits if target is None else confusion_counts(logits, target, valid, self.multilabel)
        )
        counts = counts.sum(0)
        self.tp += counts[0]
        self.fp += counts[1]
        self.fn += counts[2]

    def compute(self) -> dict[str, torch.Tensor]:
        denom = self.tp + self.fp + self.fn
        iou = torch.where(denom > 0, self.tp / denom.clamp(min=1), torch.zeros_like(denom))
        present = (self.tp + self.fn) > 0
        return {
            "iou": iou,
            "miou": iou.mean(),
            "miou_present": iou[present].mean() if present.any() else iou.new_tensor(0.0),
        }
