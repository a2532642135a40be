"""Loss terms: named, weighted objects the LightningModule sums (DESIGN.md, data flow)."""

from bevlab.losses.terms import BalancedBCE, Dice, WeightedCE, count_multiclass, count_multilabel

__all__ = ["BalancedBCE", "Dice", "WeightedCE", "count_multiclass", "count_multilabel"]
