"""The numbers of a table: the thesis' (``paper/*.csv``) and bevlab's (from the runs'
``metrics.json`` over seeds, with bootstrap replicates from their ``counts.json``), row by
row in the table's layout. IoU values are percentages here, as in the thesis;
``metrics.json`` holds fractions in [0, 1]."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from importlib import resources

import numpy as np

from bevlab.metrics import prefix_counts, read_counts
from bevlab.report.ladder import Ladder, Step, stage_job
from bevlab.report.matrix import Job, format_duration
from bevlab.report.stats import (
    MIN_CELLS,
    Estimate,
    iou,
    iou_replicates,
    seed_draws,
    sequence_draws,
)
from bevlab.report.tables import OBJECTS, Row, Run, Table, seeded


class Unscored(ValueError):
    """A mean whose every class is too rare to score (or has no value)."""


@dataclass
class RowValues:
    group: str
    method: str
    source: str  # "thesis" | "bevlab"
    values: list[float | None]  # one per column, percent
    mean: float | None
    extra: float | None = None  # delta (points) or relative drop (%)
    status: str = ""  # why bevlab has no numbers: "not run", "failed", a row note
    seeds: int = 0  # bevlab: the runs (seeds) averaged; 0 for the thesis' rows
    std: float | None = None  # bevlab: the standard deviation of the mean over seeds
    reps: np.ndarray | None = None  # bevlab: (R, columns) bootstrap replicates, percent
    scored: list[bool] | None = None  # per column: enough valid true cells (MIN_CELLS)
    samples: int | None = None  # evaluation samples and sequences the numbers rest on
    sequences: int | None = None
    extra_est: Estimate | None = None  # the extra column with its replicates
    gain: float | None = None  # bevlab: mIoU points its last quarter of training gained
    noise: float | None = None  # bevlab: the seed noise the gain is read against (points)
    ladder: Step | None = None  # bevlab: the same runs at twice the budget, where trained

    @property
    def climbing(self) -> bool:
        """Still climbing: by the budget ladder where the row's runs have a 2N rung
        (``report.ladder``: 2N gains at least 0.5 points), else the last quarter of
        training gained more than the seed noise (``bevlab.lit.curve``); False when
        unknown."""
        if self.ladder is not None:
            return self.ladder.converged is False
        return self.gain is not None and self.noise is not None and self.gain > self.noise

    def _scored(self) -> list[bool]:
        """The columns a mean may read: bevlab's, those its counts scored (Unscored without
        trusted counts: a mean of other classes is never shown); the thesis', all."""
        if self.scored is not None:
            return self.scored
        if self.source == "bevlab" and any(v is not None for v in self.values):
            raise Unscored(f"{self.method}: {self.status}")
        return [True] * len(self.values)

    def column(self, j: int) -> Estimate:
        return Estimate(self.values[j], None if self.reps is None else self.reps[:, j])

    def _mean_of(self, keep: list[bool]) -> Estimate:
        cols = [j for j, k in enumerate(keep) if k and self.values[j] is not None]
        if not cols:
            raise Unscored(f"{self.method}: every class of the mean is too rare to score")
        point = sum(self.values[j] for j in cols) / len(cols)
        reps = None if self.reps is None else self.reps[:, cols].mean(1)
        return Estimate(point, reps)

    def estimate(self) -> Estimate:
        """The row's mean with its replicates: the thesis' published mean, or bevlab's mean
        over the scored columns."""
        if self.source == "thesis" or self.mean is None:
            return Estimate(self.mean)
        return self._mean_of(self._scored())

    def group_estimates(self, table: Table) -> tuple[Estimate, Estimate]:
        """(layout mean, object mean) over the table's scored columns."""
        scored = self._scored()
        is_obj = [c in OBJECTS for _, c in table.columns]
        return (
            self._mean_of([k and not o for k, o in zip(scored, is_obj)]),
            self._mean_of([k and o for k, o in zip(scored, is_obj)]),
        )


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


# how far an IoU recomputed from counts.json may be from metrics.json's (float rounding)
AGREEMENT = 1e-6


def _column_counts(
    job: Job, prefix: str, table: Table, metrics: dict
) -> tuple[list[str], np.ndarray, int]:
    """The run's per-sequence counts of the table's columns: sequence ids, (n, 3, columns)
    and the number of samples; ValueError when ``counts.json`` is missing the prefix, is
    bad (``read_counts``), or its IoU of a column disagrees with ``metrics.json``'s."""
    name = f"{job.run_dir.name}/counts.json"
    found = prefix_counts(read_counts(job.run_dir / "counts.json"), prefix)
    if found is None:
        raise ValueError(f"no '{prefix}' in {name}")
    classes, seqs, counts, samples = found
    missing = [c for _, c in table.columns if c not in classes]
    if missing:
        raise ValueError(f"{name}: '{prefix}' has no class '{missing[0]}'")
    counts = counts[:, :, [classes.index(c) for _, c in table.columns]]
    recomputed = iou(counts.sum(0))
    for (_, c), value in zip(table.columns, recomputed):
        stated = metrics[f"{prefix}/IoU/{c}"]
        if abs(value - stated) > AGREEMENT:
            raise ValueError(
                f"{name} disagrees with metrics.json: {prefix}/IoU/{c} is {value:.6f} from "
                f"the counts, {stated:.6f} in metrics.json"
            )
    return seqs, counts, samples


def bevlab_values(
    table: Table, row: Row, jobs: dict[Run, Job], status: dict[Run, str], seeds: int = 1
) -> RowValues:
    """bevlab's row: the mean over the row's seeds (``tables.seeded``) of each column, the
    mean over the columns with enough valid true cells (``stats.MIN_CELLS``), the
    standard deviation over seeds, and bootstrap replicates over sequences and seeds."""
    out = RowValues(row.group, row.method, "bevlab", [None] * len(table.columns), None)
    if row.run is None:
        out.status = row.note or "published numbers only"
        return out
    finished = []
    for run in (seeded(row.run, k) for k in range(seeds)):
        job = jobs.get(run)
        m = job.metrics() if job is not None else None
        if m is None:
            continue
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
        finished.append((job, m))
    if not finished:
        out.status = status.get(row.run, "not run")
        return out
    vals = np.array(
        [[100 * m[f"{row.prefix}/IoU/{c}"] for _, c in table.columns] for _, m in finished]
    )  # (seeds, columns)
    out.values, out.seeds = vals.mean(0).tolist(), len(finished)
    notes = [row.note] if row.note else []
    if len(finished) < seeds:
        notes.append(f"{len(finished)} of {seeds} seeds finished")
    try:
        counts = [_column_counts(job, row.prefix, table, m) for job, m in finished]
        if any(c[0] != counts[0][0] for c in counts):
            raise ValueError("the seeds were evaluated on different sequences")
    except ValueError as e:
        # the Mean is over the classes the counts say can be scored: without trusted
        # counts there is neither a Mean nor an interval, never a Mean of other classes
        out.status = "; ".join([*notes, f"no mean nor interval: {e}"])
        return out
    seqs, first, out.samples = counts[0]
    out.sequences = len(seqs)
    true_cells = first[:, 0].sum(0) + first[:, 2].sum(0)  # TP + FN: valid true cells
    out.scored = (true_cells >= MIN_CELLS).tolist()
    draws = (
        sequence_draws(seqs),
        seed_draws(len(finished), f"{table.id}|{row.group}|{row.method}"),
    )
    out.reps = 100 * iou_replicates([c[1] for c in counts], *draws)
    keep = np.array(out._scored())
    if keep.any():
        per_seed = vals[:, keep].mean(1)
        out.mean = float(per_seed.mean())
        out.std = float(per_seed.std(ddof=1)) if len(finished) > 1 else None
    else:
        notes.append("every class too rare to score")
    plateau(out, row, [job for job, _ in finished])
    if out.ladder is not None:
        lo, hi = out.ladder.gain.interval()
        notes.append(
            f"2N ({out.ladder.upper.steps} steps) gains {out.ladder.gain.point:+.1f} "
            f"[{lo:+.1f}, {hi:+.1f}], {out.ladder.seeds} seeds: {out.ladder.reason.split(':')[0]}"
        )
    elif out.climbing:
        notes.append(f"still climbing: +{out.gain:.1f} in the last quarter (noise {out.noise:.1f})")
    out.status = "; ".join(notes)
    return out


def plateau(out: RowValues, row: Row, jobs: list[Job]) -> None:
    """The row's plateau figures, for rows of a trained model (``[<stage>/]val`` and
    viewpoint prefixes, not the baselines): the mean over seeds of the runs' last-quarter
    gain (``[<stage>/]curve/last_quarter_gain``, points) and the seed noise, the standard
    deviation over seeds, or with one seed half the width of the row's interval; and for
    a run's own val rows (``val``, or a recipe stage's ``<stage>/val``), its budget ladder's
    step to 2N where that was trained."""
    stage = row.prefix.removesuffix("/val") if row.prefix.endswith("/val") else None
    cfg = jobs[0].cfg if jobs else None
    if cfg is not None and (row.prefix == "val" or stage in (cfg.get("stages") or {})):
        own = cfg if stage is None else stage_job(cfg, stage)  # the config the row's runs train
        stored = jobs[0].stored
        ladder = Ladder.of(own, stored.path.parent, stored.records)
        out.ladder = ladder.step_from(int(own.trainer.max_steps))
    if row.prefix.endswith("val"):
        key = row.prefix.removesuffix("val") + "curve/last_quarter_gain"
    elif row.prefix.startswith("viewpoint/"):
        key = "curve/last_quarter_gain"
    else:
        return
    gains = [j.metrics().get(key) for j in jobs]
    if not gains or any(g is None for g in gains):
        return
    out.gain = 100 * float(np.mean(gains))
    if out.std is not None:
        out.noise = out.std
    elif out.mean is not None and out.reps is not None:
        lo, hi = out.estimate().interval()
        out.noise = (hi - lo) / 2


def table_values(
    table: Table, jobs: dict[Run, Job], status: dict[Run, str], seeds: int = 1
) -> list[RowValues]:
    """Interleaved rows: for each row of the table, the thesis' numbers (when the thesis has
    the row) then bevlab's (``seeds`` runs each); extra columns (delta, drop) computed from
    the means, with their replicates."""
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
            rows.append(bevlab_values(table, row, jobs, status, seeds))
    ours = [r for r in rows if r.source == "bevlab"]
    if table.extra == "delta":
        for r in ours:
            base = next(
                (s for s in ours if s.group == r.group and s.method == "from scratch"), None
            )
            if r.method != "from scratch" and base and base.mean is not None and r.mean is not None:
                r.extra_est = r.estimate() - base.estimate()
    elif table.extra == "drop" and ours and ours[0].mean:
        first = ours[0].estimate()
        for r in ours[1:]:
            if r.mean is not None:
                r.extra_est = (r.estimate() - first) / first * 100.0
    for r in ours:
        if r.extra_est is not None:
            r.extra = r.extra_est.point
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
        resumed = m.get(f"{pre}/resumed_at")  # wall time and peak: the last process's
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
                "Time": format_duration(m[f"{pre}/wall_time_s"])
                + (f" (since its resume at step {resumed[-1]})" if resumed else ""),
                "BS": str(jobs[row.run].cfg.data.batch_size),
                "status": "",
            }
        )
    return out
