"""TP / FP / FN counts per sequence of a split: what a bootstrap over sequences resamples.

Frames of one sequence are correlated (the same town, the same objects seen again), so
the unit of resampling is the sequence, not the frame. ``counts.json`` of a run holds,
per metrics prefix (``val``, ``baseline/IPM``, ``viewpoint/<rig>``, ``pretrain/val``, ...),
``{"classes": [names], "samples": n, "sequences": {seq_id: [[tp] * C, [fp] * C, [fn] * C]}}``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch


class SequenceCounts:
    """Counts (3, C) float64 per sequence id, accumulated sample by sample."""

    def __init__(self) -> None:
        self.counts: dict[str, torch.Tensor] = {}
        self.samples = 0

    def update(self, counts: torch.Tensor, seq_ids: list[str]) -> None:
        """Per-sample counts (B, 3, C) (``iou.confusion_counts``) of samples of ``seq_ids``."""
        for c, seq in zip(counts.cpu(), seq_ids):
            self.counts[seq] = self.counts[seq] + c if seq in self.counts else c.clone()
        self.samples += len(seq_ids)

    def state(self) -> dict:
        """``{"samples": n, "sequences": {seq_id: [[tp], [fp], [fn]]}}`` (JSON-ready)."""
        return {
            "samples": self.samples,
            "sequences": {k: v.tolist() for k, v in sorted(self.counts.items())},
        }

    def as_json(self, class_names: list[str]) -> dict:
        """A ``counts.json`` block: the state with its class names."""
        return {"classes": list(class_names), **self.state()}

    @classmethod
    def from_json(cls, block: dict) -> SequenceCounts:
        """The counts of a ``state()`` or ``as_json`` block."""
        out = cls()
        out.samples = int(block["samples"])
        out.counts = {
            k: torch.tensor(v, dtype=torch.float64) for k, v in block["sequences"].items()
        }
        return out

    @classmethod
    def merged(cls, parts: list[SequenceCounts]) -> SequenceCounts:
        """The counts of disjoint shards of a split (e.g. one per process), added."""
        out = cls()
        for p in parts:
            for seq, c in p.counts.items():
                out.counts[seq] = out.counts[seq] + c if seq in out.counts else c.clone()
            out.samples += p.samples
        return out


def read_counts(path: Path) -> dict[str, dict]:
    """A run's ``counts.json`` (prefix -> classes and per-sequence counts); {} when the
    run has none (it finished before counts were written); ValueError naming the file
    when it is unreadable, not in this layout, or holds a count that is negative or not
    finite."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as e:
        raise ValueError(f"{path}: unreadable ({e})") from None
    for prefix, block in data.items() if isinstance(data, dict) else [("", None)]:
        C = len(block.get("classes", [])) if isinstance(block, dict) else 0
        seqs = block.get("sequences") if isinstance(block, dict) else None
        if (
            not C
            or not isinstance(seqs, dict)
            or any(torch.tensor(v, dtype=torch.float64).shape != (3, C) for v in seqs.values())
        ):
            raise ValueError(
                f"{path}: '{prefix}' is not {{classes: [names], sequences: {{id: [[tp], [fp], [fn]]}}}}"
            )
        for seq, v in seqs.items():
            t = torch.tensor(v, dtype=torch.float64)
            if not (t.isfinite().all() and (t >= 0).all()):
                raise ValueError(
                    f"{path}: '{prefix}' sequence {seq}: counts must be finite and >= 0, got {v}"
                )
    return data


def prefix_counts(
    counts: dict[str, dict], prefix: str
) -> tuple[list[str], list[str], np.ndarray, int] | None:
    """One prefix of a run's read ``counts.json`` (``read_counts``' result): its class
    names, its sequence ids (sorted), their counts (n, 3, C) float64 in that order, and its
    number of samples; None when the run has no counts of ``prefix``."""
    block = counts.get(prefix)
    if block is None:
        return None
    seqs = sorted(block["sequences"])
    counts = np.array([block["sequences"][q] for q in seqs], dtype=np.float64)
    return list(block["classes"]), seqs, counts, int(block.get("samples", 0))
