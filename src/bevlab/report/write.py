"""Writing the report: ``tables.md`` (every table with its caption and data source, the
runs with wall time and hardware, the trend check) and one CSV per table."""

from __future__ import annotations

import csv
import io
from pathlib import Path

from bevlab.report.matrix import DataSource, Job, format_duration
from bevlab.report.tables import OBJECTS, Run, Table
from bevlab.report.trends import Finding
from bevlab.report.values import RowValues


def _fmt(v: float | None, suffix: str = "") -> str:
    return "—" if v is None else f"{v:.1f}{suffix}"


def header(table: Table) -> list[str]:
    extra = {"delta": ["Δ"], "drop": ["Δ (%)"], "split": ["layout", "objects"]}.get(
        table.extra or "", []
    )
    group = [table.group_name] if table.group_name else []
    return [*group, "method", "source", *[h for h, _ in table.columns], table.mean, *extra, "note"]


def cells(table: Table, r: RowValues) -> list[str]:
    out = [r.group] if table.group_name else []
    out += [r.method, r.source, *[_fmt(v) for v in r.values], _fmt(r.mean)]
    if table.extra == "delta":
        out.append("" if r.extra is None else f"{r.extra:+.1f}")
    elif table.extra == "drop":
        out.append("" if r.extra is None else f"{r.extra:+.1f}")
    elif table.extra == "split":
        for objects in (False, True):
            vs = [v for (_, c), v in zip(table.columns, r.values) if (c in OBJECTS) == objects]
            out.append(_fmt(sum(vs) / len(vs)) if all(v is not None for v in vs) else "—")
    out.append(r.status)
    return out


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
            + f"bevlab rows measured by the runs: {used or 'none'}.",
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
    head = ["run", "tables", "status", "wall time", "peak RSS", "hardware", "directory"]
    body = []
    for j in jobs.values():
        rec = j.record() or {}
        m = j.metrics() or {}
        wall = rec.get("wall_time_s") or m.get("wall_time_s")
        body.append(
            [
                f"`{j.name}`",
                ", ".join(j.tables),
                status.get(j.run, "reused" if m else "not run"),
                format_duration(wall) if wall else "",
                f"{rec['peak_rss_mib'] / 1024:.2f} GB" if rec.get("peak_rss_mib") else "",
                rec.get("hardware", ""),
                j.run_dir.name,
            ]
        )
    return "## Runs\n\n" + markdown_table(head, body)


def targets_section(found: list[Finding]) -> str:
    lines = ["## bevlab's targets beyond the thesis", ""]
    lines += [f"- **{f.trend}**: **{f.verdict}** ({f.numbers})." for f in found]
    return "\n".join(lines)


def trends_section(ours: list[Finding], thesis: list[Finding]) -> str:
    lines = [
        "## Trend check",
        "",
        "Each trend of the thesis, checked on bevlab's numbers of this report (and, as a "
        "check of the check, on the thesis' own numbers).",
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
    path.write_text(buf.getvalue())
