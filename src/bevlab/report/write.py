"""Writing the report: ``tables.md`` (every table with its caption and data source, the
runs with wall time and hardware, the trend check) and one CSV per table."""

from __future__ import annotations

import csv
import io
from pathlib import Path

from bevlab.formats.files import atomic_write_bytes
from bevlab.report.matrix import DataSource, Job, format_duration
from bevlab.report.stats import LEVEL, MIN_CELLS, REPLICATES, Estimate
from bevlab.report.tables import Run, Table
from bevlab.report.trends import Finding
from bevlab.report.values import RowValues, Unscored


def _fmt(v: float | None, suffix: str = "") -> str:
    return "—" if v is None else f"{v:.1f}{suffix}"


def _interval(e: Estimate) -> str:
    """`` (lo..hi)`` of an estimate with replicates, else nothing."""
    if e.reps is None:
        return ""
    lo, hi = e.interval()
    return f" ({lo:.1f}..{hi:.1f})"


def header(table: Table) -> list[str]:
    extra = {"delta": ["Δ"], "drop": ["Δ (%)"], "split": ["layout", "objects"]}.get(
        table.extra or "", []
    )
    group = [table.group_name] if table.group_name else []
    return [*group, "method", "source", *[h for h, _ in table.columns], table.mean, *extra, "note"]


def cells(table: Table, r: RowValues) -> list[str]:
    """A row's cells: bevlab's with their bootstrap intervals, ``too rare`` for a class
    without enough valid true cells, the mean with ``± std`` over seeds."""
    out = [r.group] if table.group_name else []
    scored = r.scored or [True] * len(r.values)
    cols = [
        "too rare" if not ok else _fmt(v) + ("" if v is None else _interval(r.column(j)))
        for j, (v, ok) in enumerate(zip(r.values, scored))
    ]
    mean = _fmt(r.mean)
    if r.mean is not None and r.source == "bevlab":
        mean += (f" ± {r.std:.1f}" if r.std is not None else "") + _interval(r.estimate())
    out += [r.method + (" ↑" if r.climbing else ""), r.source, *cols, mean]
    if table.extra in ("delta", "drop"):
        out.append(
            ""
            if r.extra is None
            else f"{r.extra:+.1f}" + (_interval(r.extra_est) if r.extra_est is not None else "")
        )
    elif table.extra == "split":
        out += _group_cells(table, r)
    out.append(r.status)
    return out


def _group_cells(table: Table, r: RowValues) -> list[str]:
    """The layout and object means of a row, with intervals ("too rare": no class scored)."""
    if r.mean is None or any(v is None for v in r.values):
        return ["—", "—"]
    try:
        return [_fmt(e.point) + _interval(e) for e in r.group_estimates(table)]
    except Unscored:
        return ["too rare", "too rare"]


def statistics_caption(table: Table, rows: list[RowValues]) -> str:
    """What bevlab's numbers rest on: seeds, samples, sequences, the interval, and the
    classes too rare to score."""
    ours = [r for r in rows if r.source == "bevlab" and r.mean is not None]
    if not ours:
        return "No bevlab row has finished."
    seeds = sorted({r.seeds for r in ours})
    samples = sorted({(r.samples, r.sequences) for r in ours if r.samples is not None})
    rare = sorted(
        {h for r in ours if r.scored for (h, _), ok in zip(table.columns, r.scored) if not ok}
    )
    parts = [
        f"bevlab rows: the mean of {'/'.join(map(str, seeds))} seed(s) (± the standard "
        f"deviation over seeds)",
        "on " + ", ".join(f"{n} evaluation samples in {q} sequence(s)" for n, q in samples)
        if samples
        else "on evaluation samples without per-sequence counts (no intervals)",
        f"(lo..hi): {100 * LEVEL:.0f} % bootstrap interval over sequences and seeds "
        f"({REPLICATES} replicates)",
    ]
    text = "; ".join(parts) + "."
    if any(r.climbing for r in ours):
        text += (
            " ↑: still climbing: where the same runs were trained at twice the budget "
            "(each on its own schedule), 2N gained at least 0.5 points of val mIoU "
            "(report.ladder); elsewhere, its last quarter of training gained more val mIoU "
            "(the learning curve's samples) than the seed noise (the standard deviation "
            "over seeds; one seed: half the interval)."
        )
    if rare:
        text += (
            f" Too rare to score (fewer than {MIN_CELLS} valid true cells in the split), left "
            f"out of bevlab's means: {', '.join(h.rstrip('.') for h in rare)}."
        )
    return text


def markdown_table(head: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(c.replace("|", "/") for c in row) + " |" for row in rows]
    return "\n".join(lines)


def table_section(
    table: Table, rows: list[RowValues], source: DataSource, jobs: dict[Run, Job]
) -> str:
    runs = sorted({r.run for r in table.rows if r.run is not None}, key=lambda r: r.experiment)
    used = ", ".join(f"`{jobs[r].name}` ({jobs[r].run_dir.name})" for r in runs)
    return "\n\n".join(
        [
            f"## Table {table.id}: {table.title}",
            f"Data (bevlab rows): {source.caption}. IoU in %; "
            + ("thesis rows from the thesis, " if table.thesis else "no thesis table; ")
            + f"bevlab rows measured by the runs: {used or 'none'}. "
            + statistics_caption(table, rows),
            markdown_table(header(table), [cells(table, r) for r in rows]),
        ]
    )


def compute_section(table: Table, rows: list[dict[str, str]]) -> str:
    head = ["experiment", "source", "Peak Mem.", "Epochs", "Time", "BS", "note"]
    body = [
        [
            r["method"],
            r["source"],
            r["Peak Mem."],
            r["Epochs"],
            r["Time"],
            r["BS"],
            r.get("status", ""),
        ]
        for r in rows
    ]
    return "\n\n".join(
        [
            f"## Table {table.id}: {table.title}",
            "bevlab rows: the RendBEV pretraining of each dataset's fine-tuning recipe; peak memory is "
            "the training process' resident-set high-water mark on CPU, torch's allocated peak on "
            "CUDA; epochs as Lightning counts them at the end of fit.",
            markdown_table(head, body),
        ]
    )


def runs_section(jobs: dict[Run, Job], status: dict[Run, str]) -> str:
    head = ["command", "tables", "status", "wall time", "peak RSS", "hardware", "directory"]
    body = []
    for j in jobs.values():
        rec = j.record() or {}
        costs = list(j.stage_costs().values())  # every stage, a reused pretraining's too
        peaks = [p for _, p in costs if p]
        body.append(
            [
                f"`{j.command}`",
                ", ".join(j.tables),
                status.get(j.run, "reused" if j.metrics() else "not run"),
                format_duration(sum(w for w, _ in costs)) if costs else "",
                f"{max(peaks) / 1024:.2f} GB" if peaks else "",
                rec.get("hardware", ""),
                j.run_dir.name,
            ]
        )
    caption = (
        "Wall time and peak RSS of a run: the training and evaluation of each of its stages, "
        "from its metrics.json (a shared pretraining counted in every row that reuses it, "
        "once in the total below)."
    )
    return f"## Runs\n\n{caption}\n\n" + markdown_table(head, body)


def targets_section(found: list[Finding]) -> str:
    lines = ["## bevlab's targets beyond the thesis", ""]
    lines += [f"- **{f.trend}**: **{f.verdict}** ({f.numbers})." for f in found]
    return "\n".join(lines)


def trends_section(ours: list[Finding], thesis: list[Finding]) -> str:
    lines = [
        "## Trend check",
        "",
        "Each trend of the thesis, checked on bevlab's numbers of this report (and, as a "
        "check of the check, on the thesis' own numbers). A trend is a set of margins that "
        "must be positive (e.g. RendBEV minus the better baseline): it **holds** when every "
        f"margin's {100 * LEVEL:.0f} % bootstrap interval lies above zero, **does not hold** "
        "when one lies below zero, and is **inconclusive** otherwise; the thesis' numbers "
        "have no intervals.",
        "",
    ]
    for o, t in zip(ours, thesis):
        lines.append(
            f"- **{o.trend}**: bevlab **{o.verdict}** ({o.numbers}). "
            f"Thesis: {t.verdict} ({t.numbers})."
        )
    return "\n".join(lines)


def write_csv(path: Path, head: list[str], rows: list[list[str]]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(head)
    w.writerows(rows)
    atomic_write_bytes(path, buf.getvalue().encode())  # a full disk keeps the old table
