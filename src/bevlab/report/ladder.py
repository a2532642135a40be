"""Budget ladders (issue 38): is a run converged, and how long does it take to get there?

A ladder is one training configuration at budgets N, 2N, 4N, ... (``trainer.max_steps``,
or a recipe's last stage's own, the earlier stages' held: ``at_budget``; each run on its
own schedule, not a truncated longer run) and seeds 0, 1, ..., read from
the run store or the exported records (``runs.Run``); nothing is trained here. A rung's
value is the whole-val mean IoU (points) over the classes with enough valid true cells
(``stats.MIN_CELLS``), per seed, from its ``counts.json``. The gain of N -> 2N is paired:
the same bootstrap draw of val sequences and of seeds for both rungs (``report.stats``).

- N is *converged* when 2N gains less than ``GAIN`` (0.5 points) and the 90 % interval's
  upper end is below ``UPPER`` (1 point), on at least ``SEEDS`` (2) seeds; *climbing* when
  the gain is at least ``GAIN``; otherwise (one seed, or an upper end above 1) not judged.
- A ladder's *converged rung*, once some budget is converged, is the rung of highest mean
  from the least converged budget on: its longest rung while training keeps gaining a
  little, the converged budget itself when longer runs lose (they overfit); its mean is the
  *converged value*. The *time to accuracy* is the least budget whose mean is within
  ``WITHIN`` (0.5 points) of that value: its steps and training minutes
  (``curve/train_minutes``).

A rung's *values* are its mean IoU over the scored classes and over their layout and object
groups (``GROUPS``, ``tables.OBJECTS``); *minus a baseline* is the same under the same
draws (``DRAWS``) with the baseline's counts on the same samples: ``report.compare`` prints
both, and a candidate's signs are read from them.

A candidate *reaches* a reference's converged value at the least budget whose paired
difference from it is at least -``NEAR`` (0.5) points with the 90 % interval's lower end
above ``FLOOR`` (-1 point), on ``SEEDS`` seeds (issue 38, item 4).

``python -m bevlab.report.ladder [--records reports/runs] [--stage NAME] [--reference OVERRIDES]
OVERRIDES...`` prints the ladder of the training job ``bevlab-train OVERRIDES...`` would run
(or of its recipe's stage ``NAME``, e.g. the RendBEV pretraining) and, with a reference job
('' for the default job), each rung's difference from its converged value; until a budget is
converged, the ``bevlab-train`` commands of the runs the rule needs next (``Ladder.next_runs``).
"""

from __future__ import annotations

import argparse
import copy
import shlex
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from bevlab import runs
from bevlab.config import config_hash
from bevlab.jobs.stages import recipe_stages
from bevlab.metrics import prefix_counts, read_counts
from bevlab.report.stats import (
    MIN_CELLS,
    Estimate,
    iou,
    iou_replicates,
    seed_draws,
    sequence_draws,
)
from bevlab.report.tables import OBJECTS
from bevlab.results import budget_node, final_step

GAIN = 0.5  # points: 2N gains less than this ...
UPPER = 1.0  # ... and the 90 % interval's upper end is below this: N is converged
SEEDS = 2  # the seeds a verdict needs
WITHIN = 0.5  # points: time to accuracy is the least budget this close to the converged value
FACTORS = tuple(2.0**k for k in range(-4, 5))  # budgets looked for, around the job's own
NEAR = 0.5  # points: a candidate reaches a reference's converged value when it is at most this
FLOOR = -1.0  # below it, with the paired 90 % interval's lower end above this, on SEEDS seeds
PREFIX = "val"


@dataclass
class Rung:
    """One budget's finished seeds: per seed its mean IoU (points, scored classes), its
    training minutes, its per-sequence counts (n_sequences, 3, classes; the classes named by
    ``classes``), and those of the baselines it scored on the same samples."""

    steps: int
    seeds: list[int]
    miou: list[float]
    minutes: list[float | None]
    counts: list[np.ndarray]
    sequences: list[str]
    classes: list[str]
    scored: np.ndarray  # (classes,) bool, of the first seed's counts
    baselines: dict[str, list[np.ndarray]]  # "baseline/<name>" -> per seed (n, 3, classes)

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
    """``cfg`` with ``seed=seed`` at ``steps``: the budget ``results.budget_node`` names, a
    recipe's last stage's own ``trainer.max_steps`` where it sets one (the earlier stages'
    held, as the quick matrix trains a recipe), else ``trainer.max_steps``."""
    c = copy.deepcopy(cfg)
    node, key = budget_node(c)
    node[key] = steps
    OmegaConf.update(c, "seed", seed)
    return c


def stage_job(cfg: DictConfig, stage: str) -> DictConfig:
    """The config that stage ``stage`` of the recipe ``cfg`` trains (``recipe_stages``: its
    own run when the recipes share it, a RendBEV pretraining, a density field);
    ValueError naming the stages when ``cfg`` has no such stage."""
    stages = cfg.get("stages") or {}
    if stage not in stages:
        raise ValueError(f"ladder: stage '{stage}' not in the job's stages {list(stages)}")
    return dict(recipe_stages(cfg))[stage]


def baseline_prefixes(cfg: DictConfig, data: dict) -> dict[str, str]:
    """``baseline/<name>`` -> where a run's counts hold that baseline on the samples of its
    bare ``val``: bare, or a recipe's under its last stage (``<stage>/baseline/<name>``: a
    recipe's counts repeat only the last stage's ``val`` bare, ``jobs.stages``)."""
    stages = list(cfg.get("stages") or [])
    under = f"{stages[-1]}/" if stages else ""
    return {p[len(under) :]: p for p in data if p.startswith(f"{under}baseline/")}


def read_rung(
    cfg: DictConfig, steps: int, store: Path, records: Path | None, max_seeds: int = 5
) -> Rung | None:
    """The finished seeds (0 .. max_seeds - 1, stopping at the first missing one) of
    ``cfg`` at ``steps`` in the run store ``store`` (or ``records``), with the label-free
    baselines each run scored on the same samples (``baseline_prefixes``); None when
    seed 0 has not finished. ValueError naming the file when a finished run's counts are
    missing or bad."""
    seeds, miou, minutes, counts = [], [], [], []
    baselines: dict[str, list[np.ndarray]] = {}
    sequences: list[str] = []
    classes: list[str] = []
    scored = np.zeros(0, bool)
    for seed in range(max_seeds):
        run_cfg = at_budget(cfg, steps, seed)
        run = runs.Run(run_cfg, store / config_hash(run_cfg), records)
        where = run.finished_dir()
        if where is None:
            break
        path = where / "counts.json"
        data = read_counts(path)  # read once: the method's and the baselines' counts
        found = prefix_counts(data, PREFIX)
        if found is None:
            raise ValueError(f"{path}: no '{PREFIX}' counts (needed by the ladder)")
        names, seqs, c, _ = found  # c: (n, 3, C)
        if not seeds:
            sequences, classes = seqs, list(names)
            true_cells = c[:, 0].sum(0) + c[:, 2].sum(0)
            scored = true_cells >= MIN_CELLS
        elif seqs != sequences or list(names) != classes:
            raise ValueError(f"{path}: other val sequences or classes than seed 0's")
        for name, prefix in baseline_prefixes(cfg, data).items():
            base = prefix_counts(data, prefix)
            if base is not None and base[1] == sequences and base[2].shape == c.shape:
                baselines.setdefault(name, []).append(base[2])
        seeds.append(seed)
        miou.append(100 * float(iou(c.sum(0))[scored].mean()))
        minutes.append((run.metrics() or {}).get("curve/train_minutes"))
        counts.append(c)
    if not seeds:
        return None
    every_seed = {k: v for k, v in baselines.items() if len(v) == len(seeds)}
    return Rung(steps, seeds, miou, minutes, counts, sequences, classes, scored, every_seed)


def mean_iou(counts: list[np.ndarray], scored: np.ndarray, seqs, seeds) -> Estimate:
    """Mean IoU (points) over the ``scored`` classes, mean over the seeds' per-sequence
    ``counts`` (each (n, 3, C)), with its replicates under the draws ``seqs`` and
    ``seeds``: two values under the same draws are paired."""
    point = np.mean([100 * iou(c.sum(0))[scored].mean() for c in counts])
    return Estimate(float(point), 100 * iou_replicates(counts, seqs, seeds)[:, scored].mean(1))


GROUPS = ("mIoU", "layout", "objects")  # the scored classes, and those of each group
DRAWS = "compare"  # names the draws a rung's values and its baselines' share (paired)


def group_masks(rung: Rung) -> dict[str, np.ndarray]:
    """Per group (``GROUPS``) the (classes,) mask of ``rung``'s scored classes in it."""
    objects = np.array([c in OBJECTS for c in rung.classes])
    return {"mIoU": rung.scored, "layout": rung.scored & ~objects, "objects": rung.scored & objects}


def _groups(counts: list[np.ndarray], masks, seqs, seeds) -> dict[str, Estimate]:
    return {g: mean_iou(counts, m, seqs, seeds) for g, m in masks.items() if m.any()}


def _draws(rung: Rung) -> tuple[np.ndarray, np.ndarray]:
    """The bootstrap draws of ``rung``'s val sequences and seeds that its values and its
    baselines' share (so that the differences are paired)."""
    return sequence_draws(rung.sequences), seed_draws(len(rung.seeds), DRAWS)


def values(rung: Rung) -> dict[str, Estimate]:
    """The rung's mean IoU per group (points), over its seeds."""
    return _groups(rung.counts, group_masks(rung), *_draws(rung))


def minus_baselines(rung: Rung) -> dict[str, dict[str, Estimate]]:
    """Per baseline (``baseline/<name>``) the rung minus it per group, paired: the baseline's
    counts on the same samples under the same draws, over the rung's seeds."""
    masks, draws = group_masks(rung), _draws(rung)
    mine = _groups(rung.counts, masks, *draws)
    return {
        name: {g: mine[g] - theirs for g, theirs in _groups(counts, masks, *draws).items()}
        for name, counts in sorted(rung.baselines.items())
    }


def difference(
    a: Rung, b: Rung, key: str, classes: np.ndarray | None = None
) -> tuple[Estimate, int]:
    """``b`` minus ``a`` (points, over the (C,) mask ``classes``, default ``a``'s scored
    classes) on their common seeds (seed k with seed k), paired: the same bootstrap draws of
    val sequences and of seeds (``key`` names the pair) for both; and the number of seeds.
    ValueError when they were evaluated on other val sequences or classes."""
    n = min(len(a.seeds), len(b.seeds))
    if (
        a.sequences != b.sequences
        or a.classes != b.classes
        or a.counts[0].shape != b.counts[0].shape
    ):
        raise ValueError(
            f"the runs at {a.steps} and {b.steps} steps were evaluated on "
            "other val sequences or classes; they cannot be compared"
        )
    mask = a.scored if classes is None else classes
    seqs, seeds = sequence_draws(a.sequences), seed_draws(n, key)
    mine, theirs = (mean_iou(r.counts[:n], mask, seqs, seeds) for r in (b, a))
    return mine - theirs, n


def compare(lower: Rung, upper: Rung) -> Step:
    """The paired gain of ``upper`` over ``lower`` on their common seeds, and the verdict
    on ``lower``'s budget."""
    gain, n = difference(lower, upper, f"ladder|{lower.steps}|{upper.steps}")
    point = gain.point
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
    def of(
        cls,
        cfg: DictConfig,
        store: Path | None = None,
        records: Path | None = None,
        stage: str | None = None,
    ) -> Ladder:
        """The ladder around ``cfg``'s own budget (``FACTORS``) in ``store`` (default
        ``cfg``'s run store) or ``records``; with ``stage``, the ladder of that stage of
        the recipe ``cfg`` (``stage_job``)."""
        if stage is not None:
            cfg = stage_job(cfg, stage)
        base = final_step(cfg)
        budgets = sorted({int(round(base * f)) for f in FACTORS if base * f >= 1})
        store = runs.store_root(cfg) if store is None else store
        rungs = [r for b in budgets if (r := read_rung(cfg, b, store, records)) is not None]
        steps = [compare(a, b) for a, b in zip(rungs, rungs[1:]) if b.steps == 2 * a.steps]
        return cls(rungs, steps)

    def step_from(self, steps: int) -> Step | None:
        return next((s for s in self.steps if s.lower.steps == steps), None)

    def step_to(self, steps: int) -> Step | None:
        return next((s for s in self.steps if s.upper.steps == steps), None)

    def converged_budget(self) -> int | None:
        """The least converged budget, or None."""
        return next((s.lower.steps for s in self.steps if s.converged), None)

    def converged_rung(self) -> Rung | None:
        """The rung of highest mean from the least converged budget on, or None."""
        budget = self.converged_budget()
        if budget is None:
            return None
        return max((r for r in self.rungs if r.steps >= budget), key=lambda r: r.mean)

    def time_to_accuracy(self) -> tuple[Rung, float] | None:
        """The least rung within ``WITHIN`` of the converged value (``converged_rung``'s
        mean) and that value; None while no budget is converged."""
        best = self.converged_rung()
        if best is None:
            return None
        return next(r for r in self.rungs if r.mean >= best.mean - WITHIN), best.mean

    def next_runs(self) -> list[tuple[int, int]]:
        """The (steps, seed) runs the rule needs next, the cheapest verdict first; none once a
        budget is converged: the missing seeds (up to ``SEEDS``) of the least N -> 2N not
        judged for its seeds, else those of the longest rung N and of 2N. (An N -> 2N not
        judged on ``SEEDS`` seeds, for a wide interval, is left to the rungs above it.)"""
        if not self.rungs or self.converged_budget() is not None:
            return []
        short = next((s for s in self.steps if s.converged is None and s.seeds < SEEDS), None)
        lower, upper = (short.lower, short.upper) if short else (self.rungs[-1], None)
        wanted = [(lower.steps, k) for k in range(len(lower.seeds), SEEDS)]
        if upper is None:
            return wanted + [(2 * lower.steps, k) for k in range(SEEDS)]
        return wanted + [(upper.steps, k) for k in range(len(upper.seeds), SEEDS)]

    def lines(self) -> list[str]:
        """The ladder as a Markdown table, its verdict, and the runs it needs next."""
        out = [
            "| steps | seeds | mean IoU (points) | training minutes | gain to 2N [90 %] | verdict |",
            "|---|---|---|---|---|---|",
        ]
        for r in self.rungs:
            s = self.step_from(r.steps)
            mins = "" if r.train_minutes is None else f"{r.train_minutes:.1f}"
            gain = ""
            if s is not None:
                gain = f"{_fmt(s.gain)} ({n_seeds(s.seeds)})"
            out.append(
                f"| {r.steps} | {len(r.seeds)} | {r.mean:.2f} | {mins} | {gain} "
                f"| {s.reason if s else 'no 2N run'} |"
            )
        tta, best = self.time_to_accuracy(), self.converged_rung()
        if tta is None or best is None:
            out.append("\nNo converged budget yet: time to accuracy not measured.")
        else:
            r, value = tta
            mins = "?" if r.train_minutes is None else f"{r.train_minutes:.1f}"
            out.append(
                f"\nConverged value {value:.2f} (the {best.steps}-step rung, the best from the "
                f"least converged budget on); time to accuracy (within {WITHIN}): {r.steps} "
                f"steps, {mins} training minutes."
            )
        if wanted := self.next_runs():
            runs_ = ", ".join(f"{steps} steps seed {seed}" for steps, seed in wanted)
            out.append(f"Next for the rule: {runs_}.")
        return out


def reaches(candidate: Rung, value: Rung) -> tuple[Estimate, int, bool]:
    """``candidate`` minus ``value`` (a reference's converged rung), paired, its seeds, and
    whether it reaches that value: at least -``NEAR`` points, the 90 % interval's lower
    end above ``FLOOR``, on ``SEEDS`` seeds (issue 38, item 4)."""
    d, n = difference(value, candidate, f"against|{value.steps}|{candidate.steps}")
    lo, _ = d.interval()
    return d, n, n >= SEEDS and d.point >= -NEAR and lo > FLOOR


def against(candidate: Ladder, reference: Ladder) -> list[str]:
    """Each of ``candidate``'s rungs minus ``reference``'s converged value (its
    ``converged_rung``; its longest rung, said so, while it has no converged budget) as a
    Markdown table, the least budget that reaches it (``reaches``) with its training
    minutes, that rung's comparisons with the baselines beside the reference's
    (``signs_kept``), and the verdict of issue 38's item 4 (qualifies: reaches a converged
    reference and keeps every sign)."""
    converged = reference.converged_rung()
    value = converged or reference.rungs[-1]
    status = (
        f"its converged value ({value.steps} steps)"
        if converged is not None
        else f"its longest rung ({value.steps} steps; the reference has no converged budget yet)"
    )
    out = [
        f"Against the reference: {status}, {value.mean:.2f} on {n_seeds(len(value.seeds))}.",
        "",
        "| steps | seeds | minus the reference [90 %] | reaches it |",
        "|---|---|---|---|",
    ]
    first = None
    for r in candidate.rungs:
        d, n, ok = reaches(r, value)
        out.append(f"| {r.steps} | {n} | {_fmt(d)} | {'yes' if ok else 'no'} |")
        first = first or (r if ok else None)
    if first is None:
        out.append(
            f"\nNo budget reaches it (within {NEAR}, lower end above {FLOOR}, {SEEDS} seeds)."
        )
    else:
        mins = "?" if first.train_minutes is None else f"{first.train_minutes:.1f}"
        out.append(f"\nReaches it at {first.steps} steps, {mins} training minutes.")
    shown = first or candidate.rungs[-1]
    kept = signs_kept(shown, value)
    out += [
        "",
        f"| method minus | reference ({value.steps} steps) | candidate ({shown.steps} steps) "
        "| sign kept |",
        "|---|---|---|---|",
    ]
    for name, (ref, cand, ok) in kept.items():
        out.append(f"| {name} | {_fmt(ref)} | {_fmt(cand)} | {ok} |")
    every = all(ok != "no" for _, _, ok in kept.values())
    if reference.converged_budget() is None:
        verdict = "not judged: the reference has no converged budget yet"
    elif first is None:
        verdict = "no: no budget reaches the reference"
    elif not every:
        verdict = f"no: at {first.steps} steps it loses the sign of a comparison"
    else:
        verdict = f"yes: reaches the reference at {first.steps} steps and keeps every sign"
    return out + [f"\nQualifies (issue 38, item 4): {verdict}."]


def signs_kept(candidate: Rung, reference: Rung) -> dict[str, tuple[Estimate, Estimate, str]]:
    """Per baseline both rungs scored: the reference's and the candidate's method minus it
    over the scored classes (``minus_baselines``), and whether the candidate keeps the
    reference's sign with an interval that excludes zero: "yes", "no", or "the reference's
    is inconclusive" (its interval holds zero: nothing to keep)."""
    theirs, ours = (
        {k: v["mIoU"] for k, v in minus_baselines(r).items()} for r in (reference, candidate)
    )

    def sign(e: Estimate) -> int:
        lo, hi = e.interval()
        return 1 if lo > 0 else -1 if hi < 0 else 0

    out = {}
    for name in sorted(theirs.keys() & ours.keys()):
        want = sign(theirs[name])
        ok = (
            "the reference's is inconclusive"
            if want == 0
            else "yes"
            if sign(ours[name]) == want
            else "no"
        )
        out[name] = (theirs[name], ours[name], ok)
    return out


def n_seeds(n: int) -> str:
    """``1 seed``, ``2 seeds``."""
    return f"{n} seed{'s' if n != 1 else ''}"


def _fmt(e: Estimate) -> str:
    lo, hi = e.interval()
    return f"{e.point:+.2f} [{lo:+.2f}, {hi:+.2f}]"


def budget_override(cfg: DictConfig) -> str:
    """The override key of ``cfg``'s budget (``results.budget_node``): its last stage's
    ``++stages.<name>.trainer.max_steps``, else ``trainer.max_steps``."""
    node, _ = budget_node(cfg)
    if node is cfg.trainer:
        return "trainer.max_steps"
    return f"++stages.{list(cfg.stages)[-1]}.trainer.max_steps"


def train_overrides(cfg: DictConfig, overrides: list[str], steps: int, seed: int) -> list[str]:
    """``overrides`` (those that compose ``cfg``) with the budget at ``steps`` and ``seed``
    in place of theirs: the ``bevlab-train`` arguments of that rung's run."""
    key = budget_override(cfg)
    own = {key.lstrip("+"), "seed"}
    kept = [o for o in overrides if o.split("=", 1)[0].lstrip("+") not in own]
    return [*kept, f"{key}={steps}", f"seed={seed}"]


def job_lines(cfg: DictConfig, records: Path | None = runs.RECORDS) -> list[str]:
    """A finished job's ladder (its run store and ``records``) for the end of its run, its
    time to accuracy included (``Ladder.lines``); one line saying why for a job without a
    ladder (a density field has no val counts)."""
    try:
        return Ladder.of(cfg, records=records).lines()
    except ValueError as e:
        return [f"no budget ladder: {e}"]


def main(argv=None) -> None:
    from bevlab.sweep.trial import compose_train

    p = argparse.ArgumentParser(description="the budget ladder of a training job")
    p.add_argument("--records", type=Path, default=runs.RECORDS)
    p.add_argument(
        "--reference",
        metavar="OVERRIDES",
        help="a reference job's overrides in one argument ('' for the default job): each "
        "rung is compared with its converged value",
    )
    p.add_argument("--stage", help="the ladder of this stage of the job's recipe (e.g. pretrain)")
    p.add_argument("overrides", nargs="*", help="the job's bevlab-train overrides")
    a = p.parse_args(argv)

    def of(cfg: DictConfig, overrides: list[str], stage: str | None = None) -> Ladder:
        found = Ladder.of(cfg, records=a.records, stage=stage)
        if not found.rungs:
            raise SystemExit(f"no finished run of bevlab-train {' '.join(overrides)} at any budget")
        return found

    job = compose_train(a.overrides)
    ladder = of(job, a.overrides, a.stage)
    print("\n".join(ladder.lines()))
    if a.stage is None:
        for steps, seed in ladder.next_runs():
            print(f"  bevlab-train {shlex.join(train_overrides(job, a.overrides, steps, seed))}")
    if a.reference is not None:
        ref = a.reference.split()
        print("\n" + "\n".join(against(ladder, of(compose_train(ref), ref))))


if __name__ == "__main__":
    main()
