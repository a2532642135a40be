"""``python -m bevlab.report [--profile quick] [--tables 3.1,4.2] [--seeds 3] [--no-train] [overrides]``
(``make reproduce-tables PROFILE=...``): run the matrix of every results table (finished
runs are reused, unfinished ones resumed, finished ones exported to ``reports/runs/``,
whose records a fresh clone reuses without training), then write ``reports/<profile>/``: ``tables.md``
(thesis and bevlab numbers side by side, bevlab's with seeds and bootstrap intervals, data
source, runs with wall time and hardware, the trend check by intervals), one CSV per table and the figures. Extra arguments are training
overrides given to every run (e.g. ``trainer.accelerator=gpu``)."""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from bevlab.cli import log_to_stdout
from bevlab.config import register_resolvers
from bevlab.formats.files import atomic_write_bytes
from bevlab.report import budgets, figures, matrix, tables, trends, values, write

log = logging.getLogger(__name__)


def select(ids: str | None) -> list[tables.Table]:
    if not ids:
        return list(tables.TABLES) + [tables.COMPUTE]
    return [tables.by_id(i.strip()) for i in ids.split(",") if i.strip()]


def main(argv: list[str] | None = None) -> int:
    log_to_stdout()
    ap = argparse.ArgumentParser(prog="python -m bevlab.report", description=__doc__)
    ap.add_argument("--profile", default="quick", choices=matrix.PROFILES)
    ap.add_argument("--tables", default=None, help="comma-separated table ids (default: all)")
    ap.add_argument("--out", default="reports", help="reports root (reports/<profile>/)")
    ap.add_argument("--no-train", action="store_true", help="only write what finished runs give")
    ap.add_argument(
        "--seeds",
        type=int,
        default=None,
        help="seeds of every run that enters a trend (default: 3; 1 on the smoke profile)",
    )
    ap.add_argument("overrides", nargs="*", help="training overrides for every run")
    args = ap.parse_args(argv)
    register_resolvers()
    t0 = time.time()
    try:
        chosen = select(args.tables)
    except KeyError as e:
        ap.error(f"--tables: {e.args[0]}")
    extra = tuple(args.overrides)
    datasets = {r.dataset or t.dataset for t in chosen for r in t.rows if r.run is not None}
    sources = {d: matrix.data_source(d, extra) for d in sorted(datasets)}
    n_seeds = args.seeds if args.seeds is not None else (1 if args.profile == "smoke" else 3)
    if n_seeds < 1:
        ap.error(f"--seeds: expected an integer >= 1, got {n_seeds}")
    seeds = {t.id: n_seeds for t in chosen if t.id in trends.TREND_TABLES}
    records = Path(args.out) / "runs"
    jobs = matrix.plan(chosen, args.profile, sources, extra, seeds, records)
    budget_section = []
    if args.profile == "quick" and not matrix.sets_budget(extra):
        budget_section = [
            "## Budgets of the quick matrix",
            "Each kind of run (a recipe's stage included) trains for its budget "
            "(`bevlab.report.budgets`), set from the ladder of one job of that kind; "
            "the verdict is what that ladder says of the budget now.",
            "\n".join(budgets.verdict_lines(records=records)),
        ]
        print("[report] budgets of the quick matrix:\n" + budget_section[-1])
    status = matrix.run_all(jobs, train=not args.no_train)

    out = Path(args.out) / args.profile
    out.mkdir(parents=True, exist_ok=True)
    res: dict[str, list[values.RowValues]] = {}
    sections = [
        f"# bevlab: the thesis' results tables ({args.profile} profile)",
        f"Written {time.strftime('%Y-%m-%d %H:%M')} by `make reproduce-tables PROFILE={args.profile}`"
        f"{' ' + ' '.join(extra) if extra else ''}. Thesis rows are the thesis' numbers; bevlab "
        "rows are measured here. A bevlab row with a note and no numbers is a path bevlab has "
        "not built, or a run that has not finished.",
        *budget_section,
    ]
    for t in chosen:
        if t is tables.COMPUTE:
            rows = values.compute_values(t, jobs)
            sections.append(write.compute_section(t, rows))
            write.write_csv(
                out / "table_3_3.csv",
                list(rows[0]) if rows else [],
                [list(r.values()) for r in rows],
            )
            continue
        rows = values.table_values(t, jobs, status, seeds.get(t.id, 1))
        res[t.id] = rows
        sections.append(write.table_section(t, rows, sources[t.dataset], jobs))
        write.write_csv(
            out / f"table_{t.id.replace('.', '_')}.csv",
            write.header(t),
            [write.cells(t, r) for r in rows],
        )
    sections.append(make_figures(res, jobs, out, [t for t in chosen if t.id in res], seeds))
    sections.append(write.runs_section(jobs, status))
    sections.append(
        write.trends_section(trends.check_trends(res, "bevlab"), trends.check_trends(res, "thesis"))
    )
    sections.append(write.targets_section(trends.check_trends(res, "bevlab", trends.TARGETS)))
    stages = {k: c for j in jobs.values() for k, c in j.stage_costs().items()}
    spent = sum(wall for wall, _ in stages.values())
    sections.append(
        f"Wall time of this invocation: {matrix.format_duration(time.time() - t0)}; training "
        f"and evaluation of the {len(stages)} finished stages of the {len(jobs)} runs (each "
        f"once, a shared pretraining too; their metrics.json, wherever they trained): "
        f"{matrix.format_duration(spent)}."
    )
    atomic_write_bytes(out / "tables.md", ("\n\n".join(sections) + "\n").encode())
    failed = [j.name for r, j in jobs.items() if status.get(r) == "failed"]
    print(
        f"[report] wrote {out / 'tables.md'} ({len(chosen)} tables, {len(jobs)} runs"
        f"{f', {len(failed)} failed' if failed else ''})"
    )
    return 1 if failed else 0


def make_figures(
    res: dict, jobs: dict, out: Path, shown: list[tables.Table], seeds: dict[str, int]
) -> str:
    """Draw the figures, and the learning curves of each ``shown`` table; one that fails
    is reported (in tables.md and on the console) and the report is written all the same."""
    made, failed = [], []
    qual = next((j for r, j in jobs.items() if r.experiment == "nuscenes_5pct"), None)
    curves = [
        (
            f"learning_curves_{t.id.replace('.', '_')}.png",
            lambda t=t: figures.learning_curves_figure(t, jobs, seeds.get(t.id, 1), out),
        )
        for t in shown
    ]
    for name, draw in (
        ("label_fraction.png", lambda: figures.label_fraction_figure(res, out)),
        ("viewpoints.png", lambda: figures.viewpoint_figure(res, out)),
        ("qualitative.png", lambda: qual and figures.qualitative_figure(qual.run_dir, out)),
        *curves,
    ):
        try:
            if draw():
                made.append(f"`{name}`")
        except Exception as e:  # a figure must not cost the tables
            log.error("[report] figure %s failed: %s: %s", name, type(e).__name__, e)
            failed.append(f"`{name}` ({type(e).__name__}: {e})")
    return (
        "Figures: "
        + (", ".join(made) or "none")
        + (f". Failed: {'; '.join(failed)}." if failed else ".")
    )


if __name__ == "__main__":
    raise SystemExit(main())
