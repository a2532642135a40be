"""Budget ladders (issue 38): is a run converged, and how long does it take to get there?

A ladder is one training configuration at budgets N, 2N, 4N, ... (``trainer.max_steps``,
each run on its own schedule, not a truncated longer run) and seeds 0, 1, ..., read from
the run store or the exported records (``runs.Run``); nothing is trained here. A rung's
value is the whole-val mean IoU (points) over the classes with enough valid true cells
(``stats.MIN_CELLS``), per seed, from its ``counts.json``. The gain of N -> 2N is paired:
the same bootstrap draw of val sequences and of seeds for both rungs (``report.stats``).

- N is *converged* when 2N gains less than ``GAIN`` (0.5 points) and the 90 % interval's
  upper end is below ``UPPER`` (1 point), on at least ``SEEDS`` (2) seeds; *climbing* when
  the gain is at least ``GAIN``; otherwise (one seed, or an upper end above 1) not judged.
- A ladder's *converged value* is the mean of its longest rung once some budget is
  converged; its *time to accuracy* is the least budget whose mean is within ``WITHIN``
  (0.5 points) of that value: its steps and training minutes (``curve/train_minutes``).

``python -m bevlab.report.ladder [--records reports/runs] OVERRIDES...`` prints the ladder
of the training job ``bevlab-train OVERRIDES...`` would run.
"""

from __future__ import annotations

import argparse
import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from bevlab import runs
from bevlab.config import config_hash
from bevlab.metrics import prefix_counts
from bevlab.report.stats import (
    MIN_CELLS,
    Estimate,
    iou,
    iou_replicates,
    seed_draws,
    sequence_draws,
)

GAIN = 0.5  # points: 2N gains less than this ...
UPPER = 1.0  # ... and the 90 % interval's upper end is below this: N is converged
SEEDS = 2  # the seeds a verdict needs
WITHIN = 0.5  # points: time to accuracy is the least budget this close to the converged value
FACTORS = tuple(2.0**k for k in range(-4, 5))  # budgets looked for, around the job's own
PREFIX = "val"


@dataclass
class Rung:
    """One budget's finished seeds: per seed its mean IoU (points, scored classes), its
    training minutes, and its per-sequence counts (n_sequences, 3, classes)."""

    steps: int
    seeds: list[int]
    miou: list[float]
    minutes: list[float | None]
    counts: list[np.ndarray]
    sequences: list[str]
    scored: np.ndarray  # (classes,) bool, of the first seed's counts

    @property
    def mean(self) -> float:
        return float(np.mean(self.miou))

    @property
    def train_minutes(self) -> float | None:
        known = [m for m in self.minutes if m is not None]
        return float(np.mean(known)) if known else None


@dataclass
class Step:
    """N -> 2N: the paired gain (points) and the verdict on N (True converged, False
    climbing, None not judged) with its reason."""

    lower: Rung
    upper: Rung
    gain: Estimate
    seeds: int
    converged: bool | None
    reason: str


def at_budget(cfg: DictConfig, steps: int, seed: int) -> DictConfig:
    """``cfg`` with ``trainer.max_steps=steps`` and ``seed=seed`` (the ladder's runs)."""
    c = copy.deepcopy(cfg)
    OmegaConf.update(c, "trainer.max_steps", steps)
    OmegaConf.update(c, "seed", seed)
    return c


def read_rung(
    cfg: DictConfig, steps: int, store: Path, records: Path | None, max_seeds: int = 5
) -> Rung | None:
    """The finished seeds (0 .. max_seeds - 1, stopping at the first missing one) of
    ``cfg`` at ``steps`` in the run store ``store`` (or ``records``); None when seed 0 has
    not finished. ValueError naming the file when a finished run's counts are missing or
    bad."""
    seeds, miou, minutes, counts = [], [], [], []
    sequences: list[str] = []
    scored = np.zeros(0, bool)
    for seed in range(max_seeds):
        c = at_budget(cfg, steps, seed)
        run = runs.Run(c, store / config_hash(c), records)
        where = run.finished_dir()
        if where is None:
            break
        _, seqs, c, _ = prefix_counts(where / "counts.json", PREFIX)  # c: (n, 3, C)
        if not seeds:
            sequences = seqs
            true_cells = c[:, 0].sum(0) + c[:, 2].sum(0)
            scored = true_cells >= MIN_CELLS
        elif seqs != sequences:
            raise ValueError(f"{where}/counts.json: other val sequences than seed 0's")
        seeds.append(seed)
        miou.append(100 * float(iou(c.sum(0))[scored].mean()))
        minutes.append((run.metrics() or {}).get("curve/train_minutes"))
        counts.append(c)
    if not seeds:
        return None
    return Rung(steps, seeds, miou, minutes, counts, sequences, scored)


def compare(lower: Rung, upper: Rung) -> Step:
    """The paired gain of ``upper`` over ``lower`` on their common seeds, and the verdict
    on ``lower``'s budget."""
    n = min(len(lower.seeds), len(upper.seeds))
    if lower.sequences != upper.sequences or lower.counts[0].shape != upper.counts[0].shape:
        raise ValueError(
            f"ladder: the runs at {lower.steps} and {upper.steps} steps were evaluated on "
            "other val sequences or classes; they cannot be compared"
        )
    seqs = sequence_draws(lower.sequences)
    seeds = seed_draws(n, f"ladder|{lower.steps}|{upper.steps}")
    keep = lower.scored

    def reps(r: Rung) -> np.ndarray:
        return 100 * iou_replicates(r.counts[:n], seqs, seeds)[:, keep].mean(1)

    point = float(np.mean(upper.miou[:n]) - np.mean(lower.miou[:n]))
    gain = Estimate(point, reps(upper) - reps(lower))
    _, hi = gain.interval()
    if point >= GAIN:
        verdict, why = False, f"climbing: 2N gains {point:+.2f} >= {GAIN}"
    elif n < SEEDS:
        verdict, why = None, f"not judged: {n} seed (the rule needs {SEEDS})"
    elif hi >= UPPER:
        verdict, why = None, f"not judged: the gain's upper end {hi:.2f} >= {UPPER}"
    else:
        verdict, why = True, f"converged: 2N gains {point:+.2f}, upper end {hi:.2f} < {UPPER}"
    return Step(lower, upper, gain, n, verdict, why)


@dataclass
class Ladder:
    rungs: list[Rung]  # by budget
    steps: list[Step]  # between consecutive rungs that are a factor 2 apart

    @classmethod
    def of(cls, cfg: DictConfig, store: Path | None = None, records: Path | None = None) -> Ladder:
        """The ladder around ``cfg``'s own budget (``FACTORS``) in ``store`` (default
        ``cfg``'s run store) or ``records``."""
        base = int(cfg.trainer.max_steps)
        budgets = sorted({int(round(base * f)) for f in FACTORS if base * f >= 1})
        store = runs.store_root(cfg) if store is None else store
        rungs = [r for b in budgets if (r := read_rung(cfg, b, store, records)) is not None]
        steps = [compare(a, b) for a, b in zip(rungs, rungs[1:]) if b.steps == 2 * a.steps]
        return cls(rungs, steps)

    def step_from(self, steps: int) -> Step | None:
        return next((s for s in self.steps if s.lower.steps == steps), None)

    def converged_budget(self) -> int | None:
        """The least converged budget, or None."""
        return next((s.lower.steps for s in self.steps if s.converged), None)

    def time_to_accuracy(self) -> tuple[Rung, float] | None:
        """The least rung within ``WITHIN`` of the converged value (the longest rung's
        mean) and that value; None while no budget is converged."""
        if self.converged_budget() is None:
            return None
        value = self.rungs[-1].mean
        return next(r for r in self.rungs if r.mean >= value - WITHIN), value

    def lines(self) -> list[str]:
        """The ladder as a Markdown table and its verdict."""
        out = [
            "| steps | seeds | mean IoU (points) | training minutes | gain to 2N [90 %] | verdict |",
            "|---|---|---|---|---|---|",
        ]
        for r in self.rungs:
            s = self.step_from(r.steps)
            mins = "" if r.train_minutes is None else f"{r.train_minutes:.1f}"
            gain = ""
            if s is not None:
                lo, hi = s.gain.interval()
                gain = f"{s.gain.point:+.2f} [{lo:+.2f}, {hi:+.2f}] ({s.seeds} seeds)"
            out.append(
                f"| {r.steps} | {len(r.seeds)} | {r.mean:.2f} | {mins} | {gain} "
                f"| {s.reason if s else 'no 2N run'} |"
            )
        tta = self.time_to_accuracy()
        if tta is None:
            out.append("\nNo converged budget yet: time to accuracy not measured.")
        else:
            r, value = tta
            mins = "?" if r.train_minutes is None else f"{r.train_minutes:.1f}"
            out.append(
                f"\nConverged value {value:.2f} (the longest rung, {self.rungs[-1].steps} "
                f"steps); time to accuracy (within {WITHIN}): {r.steps} steps, {mins} "
                "training minutes."
            )
        return out


def main(argv=None) -> None:
    from bevlab.sweep.trial import compose_train

    p = argparse.ArgumentParser(description="the budget ladder of a training job")
    p.add_argument("--records", type=Path, default=Path("reports/runs"))
    p.add_argument("overrides", nargs="*", help="the job's bevlab-train overrides")
    a = p.parse_args(argv)
    ladder = Ladder.of(compose_train(a.overrides), records=a.records)
    if not ladder.rungs:
        raise SystemExit(f"no finished run of bevlab-train {' '.join(a.overrides)} at any budget")
    print("\n".join(ladder.lines()))


if __name__ == "__main__":
    main()
