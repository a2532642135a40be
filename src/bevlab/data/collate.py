"""Batches of samples and the samples left out of them: ``collate`` (the datamodules'
``collate_fn``) and ``report_skipped`` (the bad samples an epoch or an evaluation skipped,
with ``data.on_error=skip``)."""

from __future__ import annotations

import logging

import torch

from bevlab.data.batch import Batch

log = logging.getLogger(__name__)


def collate(samples: list[dict]) -> Batch:
    """Stack tensors; ``meta`` becomes a list of dicts; skipped samples (bad files, with
    ``data.on_error=skip``) are dropped and their messages listed under ``skipped``. A
    batch of skipped samples only has ``meta == []``."""
    good = [s for s in samples if "skipped" not in s]
    out = {k: torch.stack([s[k] for s in good]) for k in (good[0] if good else {}) if k != "meta"}
    out["meta"] = [s["meta"] for s in good]
    out["skipped"] = [s["skipped"] for s in samples if "skipped" in s]
    return Batch(**out)


def report_skipped(messages: list[str], where: str) -> None:
    """Print the bad samples skipped in an epoch or an evaluation, each file once."""
    if messages:
        lines = "\n  ".join(sorted(set(messages)))
        log.warning(
            "%s: skipped %d bad sample(s) (data.on_error=skip):\n  %s", where, len(messages), lines
        )
