"""Intervals of the report: the bootstrap over sequences and seeds on hand-made counts, the
verdict by intervals, paired differences, seeds and classes too rare to score."""

import json

import numpy as np
import pytest
from omegaconf import OmegaConf

from bevlab import runs
from bevlab.report import matrix, stats, tables, trends, values
from bevlab.report.tables import Run, seeded


def test_verdict_reads_intervals_not_points():
    sure = stats.Estimate(2.0, np.array([1.0, 2.0, 3.0] * 10))
    noisy = stats.Estimate(2.0, np.array([-3.0, 2.0, 7.0] * 10))
    worse = stats.Estimate(-2.0, np.array([-3.0, -2.0, -1.0] * 10))
    assert stats.verdict([sure]) == "holds"
    assert stats.verdict([sure, noisy]) == "inconclusive"  # the point says holds
    assert stats.verdict([noisy, worse]) == "does not hold"
    assert stats.verdict([stats.Estimate(0.5)]) == "holds"  # no replicates: the point
    assert stats.verdict([stats.Estimate(0.0)]) == "inconclusive"


def test_iou_replicates_resample_whole_sequences():
    # two sequences of one class: A has TP 1, FN 1 (IoU 1/2), B has TP 3, FP 1 (IoU 3/4)
    a = np.array([[1.0], [0.0], [1.0]])
    b = np.array([[3.0], [1.0], [0.0]])
    counts = np.stack([a, b])  # (2 sequences, 3, 1 class)
    draws = stats.sequence_draws(["A", "B"], 400)
    reps = stats.iou_replicates([counts], draws, stats.seed_draws(1, "row", 400))[:, 0]
    # a replicate is A twice (1/2), B twice (3/4) or A + B (TP 4, FP 1, FN 1: 4/6)
    assert set(np.round(reps, 6)) == {0.5, 0.75, round(4 / 6, 6)}
    assert np.array_equal(draws, stats.sequence_draws(["A", "B"], 400))  # paired across rows
    # two seeds, one sequence: a replicate averages the drawn seeds (0, 0 / 0, 1 / 1, 1)
    seed_reps = stats.iou_replicates([a[None], b[None]], np.zeros((400, 1), int),
                                     stats.seed_draws(2, "row", 400))[:, 0]  # fmt: skip
    assert set(np.round(seed_reps, 6)) == {0.5, 0.625, 0.75}


def _job(tmp_path, run: Run, table, ious: list[float], counts: dict) -> matrix.Job:
    """A finished run with per-class IoU ``ious`` and ``counts.json`` = ``counts``."""
    d = tmp_path / "-".join([run.experiment, *run.overrides])
    d.mkdir(parents=True)
    m = {"step": 4, "val/mIoU": sum(ious) / len(ious)}
    m.update({f"val/IoU/{c}": v for (_, c), v in zip(table.columns, ious)})
    (d / "metrics.json").write_text(json.dumps(m))
    (d / "counts.json").write_text(json.dumps(counts))
    cfg = OmegaConf.create({"data": {"batch_size": 8}, "trainer": {"max_steps": 4}})
    return matrix.Job(run, [], cfg, runs.Run(cfg, d))


def _counts(table, per_seq: dict[str, list[list[float]]]) -> dict:
    classes = [c for _, c in table.columns]
    return {"val": {"classes": classes, "samples": 6, "sequences": per_seq}}


def test_rows_average_seeds_bootstrap_sequences_and_drop_rare_classes(tmp_path):
    t = tables.by_id("3.8")
    row = next(r for r in t.rows if r.run == Run("seq_t"))
    C = len(t.columns)
    # every class: TP 600 and FN 900 / 600 / 400 in each of 2 sequences (IoU 0.4 / 0.5 /
    # 0.6 for the three seeds, at least 2000 true cells), but the last class has 10 true
    # cells only: too rare to score
    jobs = {}
    for k, (iou, fn) in enumerate(((0.4, 900.0), (0.5, 600.0), (0.6, 400.0))):
        seq = [[600.0] * (C - 1) + [5.0], [0.0] * C, [fn] * (C - 1) + [0.0]]
        run = seeded(row.run, k)
        ious = [iou] * (C - 1) + [1.0]
        jobs[run] = _job(tmp_path, run, t, ious, _counts(t, {"s1": seq, "s2": seq}))
    r = values.bevlab_values(t, row, jobs, {}, seeds=3)
    assert r.seeds == 3 and r.values[0] == pytest.approx(50.0)
    assert r.scored == [True] * (C - 1) + [False]
    assert r.mean == pytest.approx(50.0)  # the rare class (100 %) is left out
    assert r.std == pytest.approx(10.0)  # std of 40, 50, 60
    assert (r.samples, r.sequences) == (6, 2)
    lo, hi = r.estimate().interval()
    assert 40.0 <= lo < 50.0 < hi <= 60.0  # identical sequences: the seeds' spread alone
    cells = "|".join(__import__("bevlab.report.write", fromlist=["cells"]).cells(t, r))
    assert "too rare" in cells and f"50.0 ± 10.0 ({lo:.1f}..{hi:.1f})" in cells
    # a seed that has not finished is named, the others still count
    (jobs[seeded(row.run, 2)].run_dir / "metrics.json").unlink()
    r = values.bevlab_values(t, row, jobs, {}, seeds=3)
    assert r.seeds == 2 and "2 of 3 seeds finished" in r.status


def test_differences_on_the_same_sequences_are_paired(tmp_path):
    """Two rows with the same counts: their difference is exactly 0 in every replicate (an
    unpaired bootstrap would give it the spread of the sequences)."""
    t = tables.by_id("3.8")
    C = len(t.columns)
    per_seq = {f"s{i}": [[100.0 * (i + 1)] * C, [50.0 * i] * C, [300.0] * C] for i in range(6)}
    iou = 2100.0 / (2100.0 + 750.0 + 1800.0)  # the counts' own: TP, FP, FN summed
    rows = []
    for row in t.rows[:2]:
        job = _job(tmp_path, row.run, t, [iou] * C, _counts(t, per_seq))
        rows.append(values.bevlab_values(t, row, {row.run: job}, {}))
    diff = rows[0].estimate() - rows[1].estimate()
    assert np.all(diff.reps == 0.0) and stats.verdict([diff]) == "inconclusive"
    lo, hi = rows[0].estimate().interval()
    assert hi - lo > 1.0  # each row alone varies with the sequences drawn


def test_missing_counts_give_the_classes_values_without_a_mean_or_interval(tmp_path):
    """The Mean is over the classes the counts can score: without counts, none is shown
    (a Mean over every class would mean something else)."""
    t = tables.by_id("3.8")
    row = t.rows[0]
    job = _job(tmp_path, row.run, t, [0.3] * len(t.columns), {})
    (job.run_dir / "counts.json").unlink()
    r = values.bevlab_values(t, row, {row.run: job}, {})
    assert r.values == pytest.approx([30.0] * len(t.columns))
    assert r.mean is None and r.reps is None
    assert "no mean nor interval: no 'val' in" in r.status
    (job.run_dir / "counts.json").write_text("{not json")
    r = values.bevlab_values(t, row, {row.run: job}, {})
    assert r.mean is None and "counts.json: unreadable" in r.status


def test_plan_trains_trend_rows_with_every_seed(tmp_path):
    sources = {"nuscenes": matrix.DataSource("nuscenes", ("dataset=synthetic_nuscenes",), "")}
    extra = (f"paths.output_dir={tmp_path}/out",)
    jobs = matrix.plan([tables.by_id("3.8")], "smoke", sources, extra, {"3.8": 3})
    seq_t = [r for r in jobs if r.experiment == "seq_t"]
    assert seq_t == [Run("seq_t"), Run("seq_t", ("seed=1",)), Run("seq_t", ("seed=2",))]
    dirs = {jobs[r].run_dir for r in seq_t}
    assert len(dirs) == 3 and all(jobs[r].cfg.seed == k for k, r in enumerate(seq_t))
    assert "3.8" in trends.TREND_TABLES


def test_a_run_still_climbing_is_marked_against_the_seed_noise(tmp_path):
    """Last-quarter gains of 3 and 5 points against a seed std of 10 points: at the
    plateau; gains of 30 and 50 points: still climbing, marked in the table."""
    from bevlab.report import write

    t = tables.by_id("3.8")
    row = next(r for r in t.rows if r.run == Run("seq_t"))
    C = len(t.columns)
    for name, gains, climbing in (("flat", (0.03, 0.05), False), ("up", (0.3, 0.5), True)):
        jobs = {}
        for k, (iou, gain) in enumerate(zip((0.4, 0.6), gains)):
            fn = 600.0 * (1 - iou) / iou  # TP 600: IoU iou
            seq = [[600.0] * C, [0.0] * C, [fn] * C]
            run = seeded(row.run, k)
            job = _job(tmp_path / name, run, t, [iou] * C, _counts(t, {"s1": seq, "s2": seq}))
            m = json.loads((job.run_dir / "metrics.json").read_text())
            (job.run_dir / "metrics.json").write_text(
                json.dumps(m | {"curve/last_quarter_gain": gain})
            )
            jobs[run] = job
        r = values.bevlab_values(t, row, jobs, {}, seeds=2)
        assert r.noise == pytest.approx(100 * np.std([0.4, 0.6], ddof=1))
        assert r.gain == pytest.approx(100 * np.mean(gains)) and r.climbing is climbing
        cells = write.cells(t, r)
        assert (f"{row.method} ↑" in cells) is climbing
        assert ("still climbing" in cells[-1]) is climbing
        assert ("↑: still climbing" in write.statistics_caption(t, [r])) is climbing
