"""Which reference frames a split uses: the labelled fraction of the training frames
(``label_fraction``: Semi-BEVseg's first-frames rule or a seeded random subset) and a
subset spread evenly over an evaluation split (``spread_subset``)."""

from __future__ import annotations

import math

import torch


def spread_subset(ds, n: int | None):
    """``n`` samples of ``ds`` spread evenly over its index (every sequence and town
    represented), or ``ds`` itself when ``n`` is unset or not smaller."""
    if not n or len(ds) <= n:
        return ds
    step = len(ds) / n
    return ds.select([ds.index[int(i * step)] for i in range(n)])


def check_label_fraction(fraction: float) -> None:
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"ablation.label_fraction: expected a value in (0, 1], got {fraction}")


def label_fraction(
    refs: list[tuple[str, int]],
    fraction: float,
    rule: str = "first",
    seed: int = 0,
    frames_per_sequence: int | None = None,
) -> list[tuple[str, int]]:
    """The labelled subset of reference frames.

    ``first`` (Semi-BEVseg's rule): the first ceil(fraction * n) frames of each sequence
    (at least one); with ``frames_per_sequence``, the first int(fraction * that) frames,
    as Semi-BEVseg counts for nuScenes (40 keyframes a scene: 5 % -> 2). ``random``: a
    seeded random subset of the same size overall.
    """
    check_label_fraction(fraction)
    by_seq: dict[str, list[int]] = {}
    for s, k in refs:
        by_seq.setdefault(s, []).append(k)
    if rule == "first":
        out = []
        for s, ks in by_seq.items():
            ks = sorted(ks)
            n = (
                int(fraction * frames_per_sequence)
                if frames_per_sequence
                else math.ceil(fraction * len(ks))
            )
            out += [(s, k) for k in ks[: max(1, n)]]
        return out
    if rule == "random":
        n = max(1, round(fraction * len(refs)))
        g = torch.Generator().manual_seed(seed)
        return [refs[i] for i in sorted(torch.randperm(len(refs), generator=g)[:n].tolist())]
    raise ValueError(f"label fraction rule must be 'first' or 'random', got '{rule}'")
