"""The numbers of a table: the thesis' (``paper/*.csv``) and bevlab's (from the runs'
``metrics.json``), row by row in the table's layout. IoU values are percentages here, as
in the thesis; ``metrics.json`` holds fractions in [0, 1]."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from importlib import resources

from bevlab.report.matrix import Job, format_duration
from bevlab.report.tables import Row, Run, Table


@dataclass
class RowValues:
    group: str
    method: str
    source: str  # "thesis" | "bevlab"
    values: list[float | None]  # one per column, percent
    mean: float | None
    extra: float | None = None  # delta (points) or relative drop (%)
    status: str = ""  # why bevlab has no numbers: "not run", "failed", a row note


def paper_rows(table: Table) -> list[dict[str, str]]:
    """The thesis' rows of ``table`` (the CSV's header: group, method, <columns>, <mean>[, Δ])."""
    text = resources.files("bevlab.report").joinpath("paper").joinpath(table.paper_file).read_text()
    return list(csv.DictReader(text.splitlines()))


def _num(text: str) -> float | None:
    text = (text or "").strip().rstrip("%")
    return float(text) if text else None


def thesis_values(table: Table, row: Row, paper: list[dict[str, str]]) -> RowValues | None:
    for p in paper:
        if p["method"] == row.method and p["group"] == row.group:
            extra_key = "Δ" if "Δ" in p else None
            return RowValues(
                row.group,
                row.method,
                "thesis",
                [_num(p[h]) for h, _ in table.columns],
                _num(p[table.mean]),
                _num(p[extra_key]) if extra_key else None,
            )
    return None


def bevlab_values(
    table: Table, row: Row, jobs: dict[Run, Job], status: dict[Run, str]
) -> RowValues:
    out = RowValues(row.group, row.method, "bevlab", [None] * len(table.columns), None)
    if row.run is None:
        out.status = row.note or "published numbers only"
        return out
    job = jobs[row.run]
    m = job.metrics()
    if m is None:
        out.status = status.get(row.run, "not run")
        return out
    key = f"{row.prefix}/mIoU"
    if key not in m:
        out.status = f"no {key} in {job.run_dir.name}/metrics.json"
        return out
    missing = [
        f"{row.prefix}/IoU/{c}" for _, c in table.columns if f"{row.prefix}/IoU/{c}" not in m
    ]
    if missing:
        out.status = f"no {missing[0]} in {job.run_dir.name}/metrics.json"
        return out
    out.values = [100 * m[f"{row.prefix}/IoU/{c}"] for _, c in table.columns]
    out.mean = 100 * m[key]
    out.status = row.note
    return out


def table_values(table: Table, jobs: dict[Run, Job], status: dict[Run, str]) -> list[RowValues]:
    """Interleaved rows: for each row of the table, the thesis' numbers (when the thesis has
    the row) then bevlab's; extra columns (delta, drop) computed from the means."""
    paper = paper_rows(table) if table.thesis else []
    rows: list[RowValues] = []
    for row in table.rows:
        t = thesis_values(table, row, paper) if table.thesis else None
        if t is None and table.thesis and not row.bevlab:
            raise ValueError(
                f"report table {table.id}: no row (group '{row.group}', method "
                f"'{row.method}') in paper/{table.paper_file}"
            )
        if t is not None:
            rows.append(t)
        if not row.published:
            rows.append(bevlab_values(table, row, jobs, status))
    ours = [r for r in rows if r.source == "bevlab"]
    if table.extra == "delta":
        for r in ours:
            base = next(
                (s for s in ours if s.group == r.group and s.method == "from scratch"), None
            )
            if r.method != "from scratch" and base and base.mean is not None and r.mean is not None:
                r.extra = r.mean - base.mean
    elif table.extra == "drop" and ours and ours[0].mean:
        for r in ours[1:]:
            if r.mean is not None:
                r.extra = 100 * (r.mean - ours[0].mean) / ours[0].mean
    return rows


def compute_values(table: Table, jobs: dict[Run, Job]) -> list[dict[str, str]]:
    """Table 3.3: peak memory, epochs, wall time and batch size of each RendBEV run (the
    thesis' row then bevlab's)."""
    paper = {p["method"]: p for p in paper_rows(table)}
    out = []
    for row in table.rows:
        p = paper[row.method]
        out.append(
            {
                "method": row.method,
                "source": "thesis",
                **{k: p[k] for k in ("Peak Mem.", "Epochs", "Time", "BS")},
            }
        )
        m = jobs[row.run].metrics() if row.run else None
        if m is None or f"{row.prefix}/wall_time_s" not in m:
            out.append(
                {
                    "method": row.method,
                    "source": "bevlab",
                    "Peak Mem.": "",
                    "Epochs": "",
                    "Time": "",
                    "BS": "",
                    "status": row.note or "not run",
                }
            )
            continue
        pre = row.prefix
        mem = m.get(f"{pre}/peak_gpu_mib")
        mem_text = (
            f"{mem / 1024:.2f} GB (GPU)"
            if mem is not None
            else f"{m[f'{pre}/peak_rss_mib'] / 1024:.2f} GB (RSS)"
        )
        out.append(
            {
                "method": row.method,
                "source": "bevlab",
                "Peak Mem.": mem_text,
                "Epochs": f"{m[f'{pre}/epoch']} ({m[f'{pre}/step']} steps)",
                "Time": format_duration(m[f"{pre}/wall_time_s"]),
                "BS": str(jobs[row.run].cfg.data.batch_size),
                "status": "",
            }
        )
    return out
