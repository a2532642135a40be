"""The quick matrix's training budgets, per kind of run and label fraction (issue 38, item 5).

A kind is a run's or a recipe stage's ``mode``: ``rendbev`` (RendBEV, alone or as a
recipe's pretraining), ``finetune``, ``supervised`` (from scratch), ``density`` (a
density field). The quick matrix trains every run and every recipe stage of a kind for
that kind's steps (``budget_overrides``), so one RendBEV pretraining still serves every
table that shows it. A kind that learns from BEV labels (``supervised``, ``finetune``)
has a budget per label fraction it was measured at: a run trains for the budget measured
at the fraction nearest its own ``ablation.label_fraction`` on a log scale (``kind_budget``;
the bands meet at the geometric mean of two measured fractions). Each budget names the job
whose budget ladder (``report.ladder``) set it; ``with_budgets`` composes a job as the
matrix trains it, every stage at its kind's budget; ``verdict_lines`` reads that ladder
from the run store and the records and says whether the budget is converged there (2N gains
less than 0.5 points on 2 seeds), climbing, or not judged yet: the budgets are a decision,
checked by data, not trusted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig

from bevlab import runs
from bevlab.jobs.stages import stage_config
from bevlab.report.ladder import Ladder, Step, at_budget, n_seeds, stage_job
from bevlab.sweep.trial import compose_train


@dataclass(frozen=True)
class Budget:
    """``steps`` for the runs of a kind, set from the ladder of the job
    ``bevlab-train *ladder`` (of its recipe's ``stage`` when given), trained on the label
    ``fraction`` (None: a kind without BEV labels, one budget at every fraction);
    ``steps`` None: no ladder can be measured yet, ``note`` says why, and the profile's own
    budget stands."""

    steps: int | None
    ladder: tuple[str, ...] = ()
    stage: str | None = None
    note: str = ""
    fraction: float | None = None


Budgets = dict[str, tuple[Budget, ...]]  # each kind's budgets, one per measured fraction

TWIN = "dataset=synthetic_nuscenes"
NUSCENES_5PCT = ("+experiment=nuscenes_5pct", TWIN)
# Each kind: its least converged budget, else its longest rung on 2 seeds, in the SkyEye
# ladders on world v3 (docs/performance.md, "Ladder runs so far"; ``verdict_lines``
# prints what the ladders say now): RendBEV climbs at every rung on 2 seeds (500 -> 1000
# +1.36, 1000 -> 2000 +0.51 (+0.16..+0.83), 2000 -> 4000 +0.78 (+0.44..+1.13)), so its
# budget is its longest rung, 4000 (an 8000-step rung would say whether 4000 is converged).
# Each ladder is the job as the matrix trains it (every stage at its kind's budget): the
# fine-tune ladder varies the fine-tuning of the pretraining of the rendbev budget. On 5 %
# of the labels longer training overfits: on 2 seeds fine-tuning's 1000 steps lost -0.52 to
# its 500 from the 2000-step pretraining and -1.08 (-1.85..-0.31) from the 4000-step one,
# and scratch's 2000 lose -1.09 to its 1000: both converged by the rule. On 20 % of the
# labels scratch's 2000 gain +0.39 (-0.07..+0.87) over its 1000 on 2 seeds: converged at
# 1000 by the rule. On 40 % of the labels scratch climbs past 1000 (2000 gains +0.88
# (+0.44..+1.31), 2 seeds): its budget there is its longest rung on 2 seeds, 2000 (a
# 4000-step rung would say whether it is converged). Fine-tuning has no 40 % ladder yet,
# so every fraction fine-tunes for the 5 % budget (the verdict table says so).
QUICK: Budgets = {
    "rendbev": (Budget(4000, NUSCENES_5PCT, "pretrain"),),
    "finetune": (Budget(500, NUSCENES_5PCT, fraction=0.05),),
    "supervised": (
        Budget(1000, ("+experiment=nuscenes_5pct_scratch", TWIN), fraction=0.05),
        Budget(1000, ("+experiment=nuscenes_20pct_scratch", TWIN), fraction=0.2),
        Budget(2000, ("+experiment=nuscenes_40pct_scratch", TWIN), fraction=0.4),
    ),
    "density": (Budget(None, note="no ladder: a density field has no val IoU"),),
}


def kind_budget(mode: str, fraction: float, budgets: Budgets) -> Budget:
    """The budget of runs of ``mode`` on the label ``fraction``: the one measured at the
    fraction nearest it on a log scale (a tie: the smaller's), or the kind's one budget
    without a fraction; ValueError naming the kinds when ``mode`` has none."""
    if mode not in budgets:
        raise ValueError(f"quick budgets: no budget for mode '{mode}' (kinds: {list(budgets)})")
    options = budgets[mode]
    if len(options) == 1 and options[0].fraction is None:
        return options[0]
    return min(options, key=lambda b: (abs(math.log(fraction / _fraction(b))), _fraction(b)))


def _fraction(b: Budget) -> float:
    if b.fraction is None:
        raise ValueError(
            f"quick budgets: each of a kind's several budgets needs its fraction ({b})"
        )
    return b.fraction


def band(b: Budget, options: tuple[Budget, ...]) -> str:
    """The label fractions whose runs ``b`` (one of its kind's ``options``) trains, e.g.
    "5 % (below 14 %)": the bands meet at the geometric means of the measured fractions."""
    if b.fraction is None:
        return "any"
    ordered = sorted(_fraction(o) for o in options)
    i = ordered.index(b.fraction)
    lo = math.sqrt(ordered[i - 1] * b.fraction) if i > 0 else None
    hi = math.sqrt(b.fraction * ordered[i + 1]) if i + 1 < len(ordered) else None
    limits = [f"from {lo:.0%}" if lo else "", f"below {hi:.0%}" if hi else ""]
    span = " ".join(x for x in limits if x) or "every fraction"
    return f"{b.fraction:.0%} ({span})".replace("%", " %")


def budget_overrides(cfg: DictConfig, budgets: Budgets = QUICK) -> tuple[str, ...]:
    """The ``bevlab-train`` overrides that train ``cfg``'s run, or each stage of its
    recipe, for its kind's steps at its label fraction (none for a kind without a budget)."""
    stages = cfg.get("stages")
    if not stages:
        steps = kind_budget(cfg.mode, cfg.ablation.label_fraction, budgets).steps
        return () if steps is None else (f"trainer.max_steps={steps}",)
    out = []
    for name, overrides in stages.items():
        stage = stage_config(cfg, overrides)
        steps = kind_budget(stage.mode, stage.ablation.label_fraction, budgets).steps
        if steps is not None:
            out.append(f"++stages.{name}.trainer.max_steps={steps}")
    return tuple(out)


def with_budgets(
    overrides: list[str], at: int | None = None, budgets: Budgets = QUICK
) -> list[str]:
    """The ``bevlab-train`` overrides of the job ``overrides`` as the quick matrix trains
    it: its ``budget_overrides`` inserted at index ``at`` (the end when None; the matrix
    puts them after the profile, so a run's own overrides win)."""
    at = len(overrides) if at is None else at
    cfg = compose_train(overrides)
    return [*overrides[:at], *budget_overrides(cfg, budgets), *overrides[at:]]


def verdict_lines(budgets: Budgets = QUICK, records: Path | None = runs.RECORDS) -> list[str]:
    """Each budget, the label fractions it trains, and what its ladder (around that
    budget) says of it, as a Markdown table."""
    out = [
        "| kind | labels | steps | ladder of | gain to 2N [90 %] | verdict |",
        "|---|---|---|---|---|---|",
    ]
    for kind, options in budgets.items():
        for b in options:
            head = f"| {kind} | {band(b, options)} |"
            job = " ".join(b.ladder) + (f" (stage {b.stage})" if b.stage else "")
            if b.steps is None:
                out.append(f"{head} the profile's | | | {b.note} |")
                continue
            cfg = compose_train(with_budgets(list(b.ladder), budgets=budgets))
            if b.stage is not None:
                cfg = stage_job(cfg, b.stage)
            ladder = Ladder.of(at_budget(cfg, b.steps, 0), records=records)
            step, below = ladder.step_from(b.steps), ladder.step_to(b.steps)
            if step is not None:
                gain, verdict = _gain(step), step.reason
            elif below is not None:  # what the rung below says: why the budget is this long
                gain = f"{_gain(below)} ({below.lower.steps} -> {b.steps})"
                verdict = (
                    f"not judged: no run at twice this budget ({2 * b.steps}); "
                    f"at {below.lower.steps}: {below.reason}"
                )
            else:
                gain, verdict = "", "not judged: no run at this budget and twice it"
            out.append(f"{head} {b.steps} | {job} | {gain} | {verdict} |")
    return out


def _gain(step: Step) -> str:
    lo, hi = step.gain.interval()
    return f"{step.gain.point:+.2f} [{lo:+.2f}, {hi:+.2f}], {n_seeds(step.seeds)}"
