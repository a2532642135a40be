"""Loss terms: named, weighted objects the LightningModule sums (DESIGN.md, data flow)."""

from bevlab.losses.terms import BalancedBCE, Dice, WeightedCE, count_multiclass, count_multilabel
from bevlab.losses.weighted import LossTerms

__all__ = ["BalancedBCE", "Dice", "LossTerms", "WeightedCE", "count_multiclass", "count_multilabel"]
