"""Metrics: masked per-class IoU accumulated over a whole split, and per sequence."""

from bevlab.metrics.iou import MaskedIoU, confusion_counts
from bevlab.metrics.sequences import SequenceCounts, prefix_counts, read_counts

__all__ = ["MaskedIoU", "SequenceCounts", "confusion_counts", "prefix_counts", "read_counts"]
