"""Metrics: masked per-class IoU accumulated over a whole split."""

from bevlab.metrics.iou import MaskedIoU

__all__ = ["MaskedIoU"]
