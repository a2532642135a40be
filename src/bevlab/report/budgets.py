"""The quick matrix's training budgets, one per kind of run (issue 38, item 5).

A kind is a run's or a recipe stage's ``mode``: ``rendbev`` (RendBEV, alone or as a
recipe's pretraining), ``finetune``, ``supervised`` (from scratch), ``density`` (a
density field). The quick matrix trains every run and every recipe stage of a kind for
that kind's steps (``budget_overrides``), so one RendBEV pretraining still serves every
table that shows it. Each budget names the job whose budget ladder (``report.ladder``)
set it; ``with_budgets`` composes a job as the matrix trains it, every stage at its
kind's budget; ``verdict_lines`` reads that ladder from the run store and the records and says
whether the budget is converged there (2N gains less than 0.5 points on 2 seeds),
climbing, or not judged yet: the budgets are a decision, checked by data, not trusted.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig

from bevlab import runs
from bevlab.jobs.stages import stage_config
from bevlab.report.ladder import Ladder, at_budget, n_seeds, stage_job
from bevlab.sweep.trial import compose_train


@dataclass(frozen=True)
class Budget:
    """``steps`` for every run of a kind, set from the ladder of the job
    ``bevlab-train *ladder`` (of its recipe's ``stage`` when given); ``steps`` None: no
    ladder can be measured yet, ``note`` says why, and the profile's own budget stands."""

    steps: int | None
    ladder: tuple[str, ...] = ()
    stage: str | None = None
    note: str = ""


NUSCENES_5PCT = ("+experiment=nuscenes_5pct", "dataset=synthetic_nuscenes")
# Each kind: its least converged budget, else its longest rung on 2 seeds, in the SkyEye
# ladders on world v3 (docs/performance.md, "Ladder runs so far"; ``verdict_lines``
# prints what the ladders say now): RendBEV climbs at every rung on 2 seeds (500 -> 1000
# +1.36, 1000 -> 2000 +0.51 (+0.16..+0.83), 2000 -> 4000 +0.78 (+0.44..+1.13)), so its
# budget is its longest rung, 4000 (an 8000-step rung would say whether 4000 is converged).
# Each ladder is the job as the matrix trains it (every stage at its kind's budget): the
# fine-tune ladder varies the fine-tuning of the pretraining of the rendbev budget. On 2
# seeds fine-tuning's 1000 steps lost -0.52 to its 500 from the 2000-step pretraining, and
# scratch's 2000 lose -1.09 to its 1000: both converged by the rule there (on 5 % of the
# labels longer training overfits); from the 4000-step pretraining its 1000 steps lose -1.08
# (-1.85..-0.31) to its 500 on 2 seeds: converged there too.
QUICK: dict[str, Budget] = {
    "rendbev": Budget(4000, NUSCENES_5PCT, "pretrain"),
    "finetune": Budget(500, NUSCENES_5PCT),
    "supervised": Budget(1000, ("+experiment=nuscenes_5pct_scratch", "dataset=synthetic_nuscenes")),
    "density": Budget(None, note="no ladder: a density field has no val IoU"),
}


def kind_budget(mode: str, budgets: dict[str, Budget]) -> Budget:
    """The budget of runs of ``mode``; ValueError naming the kinds when it has none."""
    if mode not in budgets:
        raise ValueError(f"quick budgets: no budget for mode '{mode}' (kinds: {list(budgets)})")
    return budgets[mode]


def budget_overrides(cfg: DictConfig, budgets: dict[str, Budget] = QUICK) -> tuple[str, ...]:
    """The ``bevlab-train`` overrides that train ``cfg``'s run, or each stage of its
    recipe, for its kind's steps (none for a kind without a budget)."""
    stages = cfg.get("stages")
    if not stages:
        steps = kind_budget(cfg.mode, budgets).steps
        return () if steps is None else (f"trainer.max_steps={steps}",)
    out = []
    for name, overrides in stages.items():
        steps = kind_budget(stage_config(cfg, overrides).mode, budgets).steps
        if steps is not None:
            out.append(f"++stages.{name}.trainer.max_steps={steps}")
    return tuple(out)


def with_budgets(
    overrides: list[str], at: int | None = None, budgets: dict[str, Budget] = QUICK
) -> list[str]:
    """The ``bevlab-train`` overrides of the job ``overrides`` as the quick matrix trains
    it: its ``budget_overrides`` inserted at index ``at`` (the end when None; the matrix
    puts them after the profile, so a run's own overrides win)."""
    at = len(overrides) if at is None else at
    cfg = compose_train(overrides)
    return [*overrides[:at], *budget_overrides(cfg, budgets), *overrides[at:]]


def verdict_lines(
    budgets: dict[str, Budget] = QUICK, records: Path | None = runs.RECORDS
) -> list[str]:
    """Each kind's budget and what its ladder (around that budget) says of it, as a
    Markdown table."""
    out = [
        "| kind | steps | ladder of | gain to 2N [90 %] | verdict |",
        "|---|---|---|---|---|",
    ]
    for kind, b in budgets.items():
        job = " ".join(b.ladder) + (f" (stage {b.stage})" if b.stage else "")
        if b.steps is None:
            out.append(f"| {kind} | the profile's | | | {b.note} |")
            continue
        cfg = compose_train(with_budgets(list(b.ladder), budgets=budgets))
        if b.stage is not None:
            cfg = stage_job(cfg, b.stage)
        step = Ladder.of(at_budget(cfg, b.steps, 0), records=records).step_from(b.steps)
        if step is None:
            gain, verdict = "", "not judged: no run at this budget and twice it"
        else:
            lo, hi = step.gain.interval()
            gain = f"{step.gain.point:+.2f} [{lo:+.2f}, {hi:+.2f}], {n_seeds(step.seeds)}"
            verdict = step.reason
        out.append(f"| {kind} | {b.steps} | {job} | {gain} | {verdict} |")
    return out
