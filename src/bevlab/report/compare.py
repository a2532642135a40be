"""One job's finished runs, against its baselines and another job, paired.

A job is its ``bevlab-train`` overrides (or a stage of its recipe); its runs are its
finished seeds 0, 1, ... at its own budget, found as a budget ladder finds them
(``ladder.read_rung``: the run store, else the exported records); nothing is trained here.
Each value is a whole-val mean IoU (points) over the first seed's scored classes
(``stats.MIN_CELLS``) and over their layout and object groups (``tables.OBJECTS``), the mean
over the seeds, with its 90 % bootstrap interval over val sequences and seeds. A difference
is paired: the same draws of val sequences and of seeds for both sides (seed k with seed k,
on the seeds both have), so it is the number a finding rests on.

``python -m bevlab.report.compare [--records DIR] [--stage NAME] [--minus OVERRIDES]
[--minus-stage NAME] [--seeds K[,K...]] OVERRIDES...`` prints the job, the job minus each
label-free baseline it scored on the same samples, and with ``--minus`` the other job and
the difference; ``--seeds`` keeps only those seeds of both jobs (one seed's row alone).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from omegaconf import DictConfig

from bevlab import runs
from bevlab.report.ladder import (
    GROUPS,
    Rung,
    difference,
    group_masks,
    minus_baselines,
    n_seeds,
    read_rung,
    stage_job,
    values,
)
from bevlab.report.stats import Estimate
from bevlab.results import final_step


def job_rung(
    cfg: DictConfig, records: Path | None = runs.RECORDS, stage: str | None = None
) -> Rung:
    """The finished seeds of ``cfg`` (or of its recipe's stage ``stage``) at its own budget,
    in its run store or ``records``; ValueError naming the job's budget when none finished."""
    if stage is not None:
        cfg = stage_job(cfg, stage)
    steps = final_step(cfg)
    rung = read_rung(cfg, steps, runs.store_root(cfg), records)
    if rung is None:
        raise ValueError(f"compare: no finished seed 0 of the job at {steps} steps")
    return rung


def only_seeds(rung: Rung, seeds: list[int]) -> Rung:
    """``rung`` with only its ``seeds`` (in that order); ValueError naming the seeds that
    have not finished."""
    missing = [k for k in seeds if k not in rung.seeds]
    if missing:
        raise ValueError(f"seeds {missing} have not finished (finished: {rung.seeds})")
    at = [rung.seeds.index(k) for k in seeds]
    return dataclasses.replace(
        rung,
        seeds=list(seeds),
        miou=[rung.miou[i] for i in at],
        minutes=[rung.minutes[i] for i in at],
        counts=[rung.counts[i] for i in at],
        baselines={k: [v[i] for i in at] for k, v in rung.baselines.items()},
    )


def minus(a: Rung, b: Rung) -> tuple[dict[str, Estimate], int]:
    """``a`` minus ``b`` per group (over ``a``'s scored classes) on their common seeds,
    paired (``ladder.difference``, the same draws for every group), and the number of those
    seeds. ValueError when they were evaluated on other val sequences or classes."""
    out, n = {}, 0
    for g, mask in group_masks(a).items():
        if mask.any():
            out[g], n = difference(b, a, "compare|minus", mask)
    return out, n


def _cell(e: Estimate | None, signed: bool) -> str:
    if e is None:
        return ""
    lo, hi = e.interval()
    f = "+.2f" if signed else ".2f"
    return f"{e.point:{f}} [{lo:{f}}, {hi:{f}}]"


def _row(name: str, seeds: int, groups: dict[str, Estimate], signed: bool) -> str:
    cells = " | ".join(_cell(groups.get(g), signed) for g in GROUPS)
    return f"| {name} | {n_seeds(seeds)} | {cells} |"


def lines(a: Rung, b: Rung | None = None) -> list[str]:
    """A Markdown table: the job (its steps and seeds), minus each of its baselines, and
    with ``b`` the other job and ``a`` minus ``b``; points, 90 % intervals in brackets."""
    out = [
        f"| {a.steps} steps (points, 90 % interval) | seeds | {' | '.join(GROUPS)} |",
        "|---|---|---|---|---|",
        _row("job", len(a.seeds), values(a), signed=False),
    ]
    for name, diff in minus_baselines(a).items():
        out.append(_row(f"job minus {name}", len(a.seeds), diff, signed=True))
    if b is not None:
        out.append(_row(f"other ({b.steps} steps)", len(b.seeds), values(b), signed=False))
        diff, n = minus(a, b)
        out.append(_row("job minus other", n, diff, signed=True))
    return out


def _seed_list(text: str) -> list[int]:
    try:
        return [int(k) for k in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seeds like 1 or 0,2, got '{text}'") from None


def main(argv=None) -> None:
    from bevlab.sweep.trial import compose_train

    p = argparse.ArgumentParser(
        prog="python -m bevlab.report.compare",
        description="a job's finished runs against its baselines and another job, paired",
    )
    p.add_argument("--records", type=Path, default=runs.RECORDS)
    p.add_argument("--stage", help="compare this stage of the job's recipe (e.g. pretrain)")
    p.add_argument(
        "--minus",
        metavar="OVERRIDES",
        help="the other job's overrides in one argument ('' for the default job)",
    )
    p.add_argument("--minus-stage", help="this stage of the other job's recipe")
    p.add_argument(
        "--seeds",
        type=_seed_list,
        help="only these seeds of both jobs, e.g. 1 or 0,2 (default: all)",
    )
    p.add_argument("overrides", nargs="*", help="the job's bevlab-train overrides")
    a = p.parse_args(argv)

    def rung(overrides: list[str], stage: str | None) -> Rung:
        try:
            found = job_rung(compose_train(overrides), a.records, stage)
            return found if a.seeds is None else only_seeds(found, a.seeds)
        except ValueError as e:
            raise SystemExit(f"bevlab-train {' '.join(overrides)}: {e}") from None

    job = rung(a.overrides, a.stage)
    other = None if a.minus is None else rung(a.minus.split(), a.minus_stage)
    try:
        print("\n".join(lines(job, other)))
    except ValueError as e:
        raise SystemExit(str(e)) from None


if __name__ == "__main__":
    main()
