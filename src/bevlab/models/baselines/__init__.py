"""Baselines without learning, evaluated with the same evaluator and masks (thesis 3.4.1)."""

from bevlab.models.baselines.depth_unprojection import DepthUnprojection
from bevlab.models.baselines.ipm import IPM

__all__ = ["IPM", "DepthUnprojection"]
