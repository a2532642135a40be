"""reproduce-tables: the tables' layouts against the thesis' CSVs, the run matrix (shared
runs are the same config), the values and trends, and the smoke matrix end to end."""

import json
import re
import shutil

import pytest
from omegaconf import OmegaConf

from bevlab import runs
from bevlab.config import config_hash, result_defining
from bevlab.console import format_duration
from bevlab.jobs import recipe_stages, shared_checkpoint, stage_config
from bevlab.report import matrix, tables, trends, values
from bevlab.report.__main__ import main
from bevlab.report.stats import verdict
from bevlab.report.tables import Run, Table
from bevlab.sweep.trial import compose_train
from tests.helpers import smoke_cache, smoke_config, twin_sources

ALL = [*tables.TABLES, tables.COMPUTE]


@pytest.mark.parametrize("table", [t for t in tables.TABLES if t.thesis], ids=lambda t: t.id)
def test_layout_matches_the_thesis_table(table):
    """Columns (and their order), mean and delta columns, and the rows of each table are
    the thesis' own: every thesis row is declared, every declared thesis row exists."""
    paper = values.paper_rows(table)
    head = list(paper[0])
    extra = ["Δ"] if table.extra in ("delta", "drop") else []
    assert head == ["group", "method", *[h for h, _ in table.columns], table.mean, *extra]
    declared = [(r.group, r.method) for r in table.rows if not r.bevlab]
    in_paper = [(p["group"], p["method"]) for p in paper]
    if any(r.bevlab for r in table.rows):  # bevlab tables reuse a thesis table's rows
        assert {(r.group, r.method) for r in table.rows} >= set(in_paper)
    else:
        assert declared == in_paper


def test_compute_profile_layout():
    paper = values.paper_rows(tables.COMPUTE)
    assert list(paper[0]) == ["group", "method", "Peak Mem.", "Epochs", "Time", "BS"]
    assert [p["method"] for p in paper] == [r.method for r in tables.COMPUTE.rows]


def test_compute_profile_says_when_a_runs_time_is_since_a_resume():
    class Stored:  # what compute_values reads of a job: its metrics and batch size
        cfg = OmegaConf.create({"data": {"batch_size": 8}})

        def __init__(self, metrics):
            self.m = metrics

        def metrics(self):
            return self.m

    def times(extra):
        jobs = {}
        for r in (r for r in tables.COMPUTE.rows if r.run):
            own = {"wall_time_s": 90.0, "peak_rss_mib": 2048.0, "epoch": 3, "step": 40}
            jobs[r.run] = Stored({f"{r.prefix}/{k}": v for k, v in (own | extra).items()})
        out = values.compute_values(tables.COMPUTE, jobs)
        return [r["Time"] for r in out if r["source"] == "bevlab" and r["Time"]]

    assert times({}) and not any("resume" in t for t in times({}))
    resumed = times({"resumed_at": [10, 25]})
    assert resumed and all(t.endswith("(since its resume at step 25)") for t in resumed)


def test_class_columns_are_the_datasets_classes(tmp_path):
    for t in tables.TABLES:
        cfg = smoke_config(tmp_path, [f"dataset=synthetic_{t.dataset.removeprefix('synthetic_')}"])
        names = list(cfg.dataset.class_names)
        assert all(c in names for _, c in t.columns), t.id


def _pretrain(name: str, dataset: str, tmp_path) -> dict:
    cfg = smoke_config(tmp_path, [f"+experiment={name}", f"dataset=synthetic_{dataset}"])
    stage = stage_config(cfg, cfg.stages.pretrain)
    return _comparable(stage)


def _comparable(cfg) -> dict:
    d = result_defining(cfg)
    for k in ("experiment", "stages", "pretrained_ckpt", "init_ckpt"):
        d.pop(k, None)
    return d


@pytest.mark.parametrize(
    "standalone, staged, dataset",
    [
        ("seq_t-1_t+6", "nuscenes_5pct", "nuscenes"),
        ("depth_large", "nuscenes_5pct", "nuscenes"),
        ("nuscenes_rendbev", "nuscenes_5pct", "nuscenes"),
        ("pv_pseudo", "kitti360_1pct", "kitti360"),
        ("kitti360_rendbev", "kitti360_1pct", "kitti360"),
        ("simplebev_kitti360_0pct", "simplebev_kitti360_1pct", "kitti360"),
        ("simplebev_kitti360_0pct_bts", "simplebev_kitti360_1pct_bts", "kitti360"),
    ],
)
def test_rows_read_from_a_pretraining_are_the_recipe_they_stand_for(
    tmp_path, standalone, staged, dataset
):
    """A row that shows a fine-tuning recipe's pretraining in place of a standalone recipe
    (one run instead of two) is only right if both train the same thing."""
    alone = smoke_config(tmp_path, [f"+experiment={standalone}", f"dataset=synthetic_{dataset}"])
    assert _comparable(alone) == _pretrain(staged, dataset, tmp_path)


def test_pose_noise_rows_combine_translation_and_rotation(tmp_path):
    cfg = smoke_config(
        tmp_path, ["+experiment=pose_trans_0.5_rot_2.5", "dataset=synthetic_nuscenes"]
    )
    assert (cfg.ablation.targets.pose_trans_sigma, cfg.ablation.targets.pose_rot_sigma) == (
        0.5,
        2.5,
    )
    assert cfg.dataset.multilabel  # Table 3.11 is on nuScenes


def test_plan_shares_runs_and_uses_the_synthetic_twin_without_data(tmp_path):
    sources = twin_sources(tmp_path)
    assert sources["nuscenes"].overrides == ("dataset=synthetic_nuscenes",)
    assert "no nuScenes at" in sources["nuscenes"].caption
    jobs = matrix.plan(ALL, "smoke", sources, (f"paths.output_dir={tmp_path}/out",))
    rows = [r.run for t in ALL for r in t.rows if r.run]
    assert set(jobs) == set(rows) and len(jobs) < len(rows)  # shared runs are one job
    assert jobs[Run("nuscenes_5pct")].tables == ["3.1", "3.4", "3.6", "3.8", "3.10", "3.11", "3.3"]
    assert len({j.run_dir for j in jobs.values()}) == len(jobs)
    for j in jobs.values():
        assert j.cfg.profile.name == "smoke"
        assert j.cfg.dataset.kind == "synthetic"
        assert j.run_dir == tmp_path / "out" / "runs" / config_hash(j.cfg)  # the run store
    with pytest.raises(ValueError, match="PROFILE: expected one of"):
        matrix.plan(ALL, "fast", sources)


def test_present_dataset_is_read_where_it_is(tmp_path):
    (tmp_path / "data" / "kitti360").mkdir(parents=True)
    src = matrix.data_source("kitti360", (f"paths.data_dir={tmp_path}/data",))
    assert src.overrides == () and src.caption.startswith("real KITTI-360")
    src = matrix.data_source("nuscenes", (f"paths.data_dir={tmp_path}/data",))
    assert src.overrides == ("dataset=synthetic_nuscenes",) and "no nuScenes at" in src.caption


def _fake_job(tmp_path, run: Run, metrics: dict, text: str | None = None) -> matrix.Job:
    """A finished run of 4 steps with ``metrics`` (a recipe's unprefixed last-stage keys
    added), or a metrics.json holding ``text``."""
    d = tmp_path / "-".join([run.experiment, *run.overrides])
    d.mkdir(parents=True, exist_ok=True)
    full = {"step": 4, "val/mIoU": 0.1, **metrics}
    (d / "metrics.json").write_text(json.dumps(full) if text is None else text)
    if text is None:
        (d / "counts.json").write_text(json.dumps(_counts_of(full)))
    cfg = OmegaConf.create({"data": {"batch_size": 8}, "trainer": {"max_steps": 4}})
    return matrix.Job(run, [], cfg, runs.Run(cfg, d))


def _counts_of(metrics: dict, cells: float = 1e6) -> dict:
    """A counts.json that agrees with ``metrics``' IoUs: per prefix and class, TP = IoU x
    ``cells``, FN = 1000 (every class scored, ``stats.MIN_CELLS``), FP the rest, over two
    sequences."""
    out: dict = {}
    for key, value in metrics.items():
        prefix, _, name = key.partition("/IoU/")
        if name and isinstance(value, (int, float)):
            out.setdefault(prefix, {})[name] = value
    blocks = {}
    for prefix, ious in out.items():
        tp = [q * cells for q in ious.values()]
        fn = [1000.0] * len(tp)
        fp = [cells - t - f for t, f in zip(tp, fn)]
        half = [[v / 2 for v in row] for row in (tp, fp, fn)]
        blocks[prefix] = {"classes": list(ious), "samples": 8, "sequences": {"a": half, "b": half}}
    return blocks


@pytest.mark.parametrize(
    "metrics, text, problem",
    [
        ({}, "{}", "holds no metrics"),
        ({}, '{"step": 4, "val/mIoU": 0.1', "unreadable"),  # torn
        ({"val/mIoU": 7.3}, None, "val/mIoU = 7.3 outside"),  # a percentage
        ({"val/IoU/car": -0.2}, None, "val/IoU/car = -0.2 outside"),
        ({"val/IoU/car": float("nan")}, None, "val/IoU/car is nan"),
        ({"step": 2}, None, "trained to step 2 of 4"),
        ({"step": "4"}, None, "step is '4'"),
    ],
    ids=["empty", "torn", "percent", "negative", "nan", "short", "step-type"],
)
def test_a_bad_metrics_file_is_never_reported_and_is_trained_again(
    tmp_path, metrics, text, problem
):
    t = tables.by_id("3.8")
    run = Run("seq_t")
    job = _fake_job(tmp_path, run, {**_metrics("val", t, 0.3), **metrics}, text)
    assert job.metrics() is None and problem in job.metrics_problem()
    assert str(job.run_dir / "metrics.json") in job.metrics_problem()
    lines = []
    status = matrix.run_all({run: job}, train=False, echo=lines.append)
    assert status == {run: "not run yet"}
    assert any("bad metrics" in s and problem in s for s in lines), lines
    assert any("0 finished before, 1 to run" in s for s in lines), lines
    assert "planned: 1 runs, " in lines[-1] and "no finished run to time a step by" in lines[-1]
    row = next(r for r in t.rows if r.run == run)
    ours = values.bevlab_values(t, row, {run: job}, status)
    assert ours.values == [None] * len(t.columns) and ours.status == "not run yet"


@pytest.mark.parametrize(
    "damage, problem",
    [
        (None, None),
        (lambda c: c["val"]["sequences"]["a"][0].__setitem__(0, -5.0), "must be finite and >= 0"),
        (
            lambda c: c["val"]["sequences"]["a"].__setitem__(
                2, [1000 * v for v in c["val"]["sequences"]["a"][2]]
            ),
            "disagrees with metrics.json: val/IoU/",
        ),
        ("torn", "unreadable"),
    ],
    ids=["agreeing", "negative-tp", "fn-x1000", "torn"],
)
def test_counts_are_checked_against_metrics_before_a_mean_or_interval(tmp_path, damage, problem):
    """counts.json's counts are non-negative and give metrics.json's IoUs, or the row has
    neither a Mean nor an interval (a Mean over other classes, or an interval that
    excludes its own point, was shown before)."""
    t = tables.by_id("3.8")
    run = Run("seq_t")
    job = _fake_job(tmp_path, run, _metrics("val", t, 0.3))
    path = job.run_dir / "counts.json"
    if damage == "torn":
        path.write_text(path.read_text()[:40])
    elif damage is not None:
        counts = json.loads(path.read_text())
        damage(counts)
        path.write_text(json.dumps(counts))
    row = next(r for r in t.rows if r.run == run)
    ours = values.bevlab_values(t, row, {run: job}, {})
    assert ours.values == pytest.approx([30.0] * len(t.columns))
    if problem is None:
        assert ours.mean == pytest.approx(30.0) and ours.reps is not None
        lo, hi = ours.estimate().interval()
        assert lo <= ours.mean <= hi
    else:
        assert ours.mean is None and ours.reps is None
        assert "no mean nor interval" in ours.status and problem in ours.status, ours.status


def test_a_missing_class_key_is_named_not_a_traceback(tmp_path):
    t = tables.by_id("3.8")
    m = _metrics("val", t, 0.3)
    del m[f"val/IoU/{t.columns[2][1]}"]
    job = _fake_job(tmp_path, Run("seq_t"), m)
    row = next(r for r in t.rows if r.run == Run("seq_t"))
    ours = values.bevlab_values(t, row, {Run("seq_t"): job}, {})
    assert ours.status == f"no val/IoU/{t.columns[2][1]} in seq_t/metrics.json"


def _metrics(prefix: str, table: Table, miou: float) -> dict:
    out = {f"{prefix}/mIoU": miou}
    out.update({f"{prefix}/IoU/{c}": miou for _, c in table.columns})
    return out


def test_delta_is_against_from_scratch_of_the_same_fraction(tmp_path):
    t = tables.by_id("3.7")
    jobs = {}
    for k, f in enumerate(tables.KITTI360_FRACTIONS):
        jobs[Run(f"kitti360_{f}pct_scratch")] = _fake_job(
            tmp_path, Run(f"kitti360_{f}pct_scratch"), _metrics("val", t, 0.2 + 0.1 * k)
        )
        jobs[Run(f"kitti360_{f}pct")] = _fake_job(
            tmp_path, Run(f"kitti360_{f}pct"), _metrics("val", t, 0.3 + 0.05 * k)
        )
        bts = Run(f"kitti360_{f}pct_bts")
        jobs[bts] = _fake_job(tmp_path, bts, _metrics("val", t, 0.25 + 0.1 * k))
    (jobs[Run("kitti360_50pct_bts")].run_dir / "metrics.json").unlink()  # not finished
    rows = values.table_values(t, jobs, {})
    ours = {(r.group, r.method): r for r in rows if r.source == "bevlab"}
    assert ours[("1", "RendBEV (M3D v2)")].extra == pytest.approx(10.0)
    assert ours[("10", "RendBEV (M3D v2)")].extra == pytest.approx(5.0)
    assert ours[("50", "RendBEV (M3D v2)")].extra == pytest.approx(0.0)
    assert ours[("1", "from scratch")].extra is None
    assert ours[("1", "RendBEV (BtS)")].extra == pytest.approx(5.0)
    assert ours[("50", "RendBEV (BtS)")].values == [None] * 8  # unfinished: no numbers
    thesis = {(r.group, r.method): r for r in rows if r.source == "thesis"}
    assert (
        thesis[("1", "RendBEV (M3D v2)")].mean == 33.7
        and thesis[("1", "RendBEV (M3D v2)")].extra == 12.1
    )


def test_missing_metric_and_missing_run_are_named(tmp_path):
    t = tables.by_id("3.1")
    job = _fake_job(tmp_path, Run("nuscenes_5pct"), _metrics("pretrain/val", t, 0.1))
    rows = values.table_values(t, {Run("nuscenes_5pct"): job}, {})
    ours = [r for r in rows if r.source == "bevlab"]
    assert "no pretrain/baseline/IPM/mIoU" in ours[0].status
    assert ours[2].mean == pytest.approx(10.0)
    (job.run_dir / "metrics.json").unlink()
    rows = values.table_values(t, {Run("nuscenes_5pct"): job}, {Run("nuscenes_5pct"): "failed"})
    assert [r.status for r in rows if r.source == "bevlab"] == ["failed"] * 3


def _thesis_results(tmp_path) -> dict:
    empty = {}
    for t in tables.TABLES:
        for r in t.rows:
            if r.run and r.run not in empty:
                empty[r.run] = matrix.Job(r.run, [], None, runs.Run(None, tmp_path / "none"))
    return {t.id: values.table_values(t, empty, {}) for t in tables.TABLES}


def test_every_trend_holds_on_the_thesis_numbers(tmp_path):
    """The checks read the tables as the thesis does: on its own numbers, each trend holds."""
    found = trends.check_trends(_thesis_results(tmp_path), "thesis")
    assert [f.verdict for f in found] == ["holds"] * len(trends.TRENDS), found
    assert all(
        f.verdict == "not measured"
        for f in trends.check_trends(_thesis_results(tmp_path), "bevlab")
    )


def test_a_broken_trend_is_reported(tmp_path):
    res = _thesis_results(tmp_path)
    for r in res["3.8"]:
        if r.method == "t' = t":
            r.mean = 99.0  # one frame now better than the sequences
    found = dict((f.trend, f) for f in trends.check_trends(res, "thesis"))
    f = found["more target frames help"]
    assert f.verdict == "does not hold" and "t 99.0" in f.numbers


def _smoke_args(tmp_path, *extra: str) -> list[str]:
    """The report's command line on the smoke profile, writing under ``tmp_path`` (the
    synthetic datasets come from the shared cache)."""
    return [
        "--profile",
        "smoke",
        *extra,
        "--out",
        str(tmp_path / "reports"),
        f"paths.output_dir={tmp_path}/out",
        f"paths.data_dir={tmp_path}/data",
        f"paths.cache_dir={smoke_cache()}",
    ]


@pytest.mark.slow
def test_smoke_matrix_writes_tables_and_reuses_runs(tmp_path, capsys):
    """Two tables end to end on the smoke profile (two training runs), then again: every run
    is reused and the tables are the same."""
    args = _smoke_args(tmp_path, "--tables", "3.1,4.2")
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "run 1/2 started: +experiment=nuscenes_5pct" in out and "run 2/2 finished" in out
    md = (tmp_path / "reports" / "smoke" / "tables.md").read_text()
    assert "## Table 3.1" in md and "## Table 4.2" in md and "## Trend check" in md
    assert "| RendBEV (M3D v2) | thesis | 62.4 |" in md
    ours = re.search(r"\| IPM \| bevlab \| ([0-9.]+) \(([0-9.]+)\.\.([0-9.]+)\) \|", md)
    assert ours, md
    csv = (tmp_path / "reports" / "smoke" / "table_4_2.csv").read_text().splitlines()
    assert len(csv) == 1 + 16 and csv[0].startswith("method,source,Road,Sidew.")
    figs = ("label_fraction.png", "viewpoints.png", "qualitative.png")
    for fig in (*figs, "learning_curves_3_1.png", "learning_curves_4_2.png"):
        assert (tmp_path / "reports" / "smoke" / fig).stat().st_size > 1000
    # the runs table names each run by the command that trains it under its run key
    rows = [r for r in md.split("## Runs")[1].splitlines() if "`bevlab-train " in r]
    assert len(rows) == 2
    for row in rows:
        command, directory = row.split("`")[1], row.strip(" |").rsplit("| ", 1)[1]
        assert directory.endswith(config_hash(compose_train(command.split()[1:])))
    # each run's peak memory is its own (its metrics.json), not this process' at the fork
    records = list((tmp_path / "out").rglob("report_run.json"))
    assert len(records) == 2
    # ... and exported beside the report, for a fresh clone to reuse
    assert len(list((tmp_path / "reports" / "runs").rglob("report_run.json"))) == 2
    for rec in records:
        m = json.loads((rec.parent / "metrics.json").read_text())
        peaks = [v for k, v in m.items() if k.endswith("peak_rss_mib")]
        assert json.loads(rec.read_text())["peak_rss_mib"] == max(peaks) > 0
    # runs reused from records that bevlab-train exported (no report_run.json) keep their
    # cost: every stage's wall time and peak from the metrics, each stage once in the total
    for rec in [*records, *(tmp_path / "reports" / "runs").rglob("report_run.json")]:
        rec.unlink()
    assert main(args) == 0
    assert "2 finished before, 0 to run" in capsys.readouterr().out
    md2 = (tmp_path / "reports" / "smoke" / "tables.md").read_text()
    assert (
        md2.split("## Table 3.1")[1].split("## Runs")[0]
        == md.split("## Table 3.1")[1].split("## Runs")[0]
    )
    for row in [r for r in md2.split("## Runs")[1].splitlines() if "`bevlab-train " in r]:
        wall, peak = row.split(" | ")[3:5]
        assert re.fullmatch(r"(\d+m)?\d+s", wall) and peak.endswith(" GB"), row
    walls = {}
    for m in (tmp_path / "out" / "runs").rglob("metrics.json"):
        if not (m.parent / "stages.json").is_file():  # a stage's own, or a run of one stage
            walls[m.parent] = json.loads(m.read_text())["wall_time_s"]
    assert len(walls) == 3  # RendBEV (4.2), 3.1's recipe's pretraining and fine-tuning
    total = re.search(r"the (\d) finished stages of the 2 runs \(each once.*: (.+)\.$", md2, re.M)
    assert total and total[1] == "3" and total[2] == format_duration(sum(walls.values())), md2


def _stored_run(out, experiment: str):
    """The run store's directory of the report's ``+experiment=<experiment>`` run (a
    recipe's own, not its shared stages')."""
    found = {p.parent: OmegaConf.load(p) for p in (out / "runs").glob("*/config.yaml")}
    found = {d: c for d, c in found.items() if c.get("experiment") == experiment}
    if len(found) > 1:
        found = {d: c for d, c in found.items() if c.get("stages")}
    (run,) = found
    return run


@pytest.mark.slow  # two trainings, then one again
@pytest.mark.parametrize("emptied_run", ["nuscenes_5pct", "vssim_default"])
def test_a_run_with_bad_metrics_is_trained_again_to_the_same_tables(tmp_path, capsys, emptied_run):
    """An emptied metrics.json is not a finished run: its exported record is the result
    while it exists; without it the run is named and trained again (it resumes from its
    last checkpoint, at its final step, and is evaluated anew), and the tables are what
    they were (the curve's plateau mark included)."""
    args = _smoke_args(tmp_path, "--tables", "3.1,4.2")
    assert main(args) == 0
    md = (tmp_path / "reports" / "smoke" / "tables.md").read_text()
    run = _stored_run(tmp_path / "out", emptied_run)
    emptied = run / "metrics.json"
    emptied.write_text("{}")
    capsys.readouterr()
    assert main(args) == 0
    assert "2 finished before, 0 to run" in capsys.readouterr().out  # the record's
    shutil.rmtree(tmp_path / "reports" / "runs" / run.name)
    assert main(args) == 0
    out = capsys.readouterr().out
    assert f"bad metrics, trained again: {emptied}: holds no metrics" in out
    assert "1 finished before, 1 to run" in out and "run 1/1 finished" in out
    assert json.loads(emptied.read_text())["step"] == 4
    md2 = (tmp_path / "reports" / "smoke" / "tables.md").read_text()
    tables = md.split("## Table 3.1")[1].split("## Runs")[0]  # 3.1 and 4.2
    assert md2.split("## Table 3.1")[1].split("## Runs")[0] == tables


@pytest.mark.slow
def test_a_failed_run_is_reported_and_the_matrix_goes_on(tmp_path):
    sources = twin_sources(tmp_path)
    extra = (f"paths.output_dir={tmp_path}/out", f"paths.cache_dir={smoke_cache()}")
    jobs = matrix.plan([tables.by_id("3.8")], "smoke", sources, extra)
    bad = jobs[Run("seq_t")]
    bad.overrides.append("trainer.on_nonfinite=explode")  # check_job refuses it before training
    lines = []
    status = matrix.run_all({Run("seq_t"): bad}, echo=lines.append)
    assert status == {Run("seq_t"): "failed"}
    assert any("FAILED" in s and "trainer.on_nonfinite" in s for s in lines), lines
    rows = values.table_values(tables.by_id("3.8"), jobs, status)
    assert next(r for r in rows if r.source == "bevlab").status == "failed"


@pytest.mark.slow
def test_smoke_matrix_of_every_table(tmp_path):
    args = _smoke_args(tmp_path)
    assert main(args) == 0
    md = (tmp_path / "reports" / "smoke" / "tables.md").read_text()
    for t in ALL:
        assert f"## Table {t.id}:" in md
    for t in tables.TABLES:
        rows = (tmp_path / "reports" / "smoke" / f"table_{t.id.replace('.', '_')}.csv").read_text()
        n_thesis = sum(1 for line in rows.splitlines() if ",thesis," in line)
        n_ours = sum(1 for line in rows.splitlines() if ",bevlab," in line)
        assert n_ours == sum(1 for r in t.rows if not r.published)
        assert n_thesis == (len(values.paper_rows(t)) if t.thesis else 0) or t.id.startswith("4.2-")
    # every trend's runs were there; smoke's 4 val samples leave some means too rare to score
    reasons = re.findall(r"bevlab \*\*not measured\*\* \((.*?)\)\. Thesis:", md)
    assert all(r.endswith("every class of the mean is too rare to score") for r in reasons), reasons


@pytest.mark.parametrize(
    "args, message",
    [
        (["--tables", "9.9", "--no-train"], "--tables: no table '9.9'; expected one of"),
        (["--profile", "fast"], "argument --profile: invalid choice: 'fast'"),
    ],
)
def test_bad_arguments_name_the_option(args, message, capsys):
    with pytest.raises(SystemExit) as e:
        main(args)
    assert e.value.code == 2 and message in capsys.readouterr().err


def _study_results(table: str, objects: dict[str, float], layout: float = 30.0) -> dict:
    t = tables.by_id(table)
    rows = []
    for method, obj in objects.items():
        vals = [obj if c in tables.OBJECTS else layout for _, c in t.columns]
        row = values.RowValues("", method, "bevlab", vals, sum(vals) / len(vals))
        row.scored = [True] * len(vals)  # as its counts would say
        rows.append(row)
    return {table: rows}


def test_motion_target_measures_the_recovered_share_or_says_there_is_nothing_to_recover():
    # static, plain, mask, mask what moved, flow, gated flow
    names = [r.method for r in tables.by_id("motion").rows]

    def check(objects):
        return trends.motion_recovered(
            _study_results("motion", dict(zip(names, objects))), "bevlab"
        )

    m, text = check((10, 4, 5, 4, 8, 6))
    assert verdict(m) == "holds" and "the better (flow) recovers 67 % of the loss" in text
    m, text = check((10, 4, 5, 4, 6, 3))
    assert verdict(m) == "does not hold" and "recovers 33 %" in text
    m, text = check((10, 4, 5, 4, 6, 9))
    assert verdict(m) == "holds" and "the better (gated flow) recovers 83 %" in text
    m, text = check((10, 4, 5, 7.6, 6, 3))
    assert verdict(m) == "holds" and "the better (masking what moved) recovers 60 %" in text
    m, text = check((0.5, 0.7, 0.6, 0.6, 0.1, 0.2))
    assert verdict(m) == "does not hold" and "loses no object IoU to motion here" in text
    assert "nan" not in text


def test_objects_target_compares_the_better_option_with_the_default_and_depth_unprojection():
    names = [r.method for r in tables.by_id("objects").rows]  # unproj, default, objects, weights
    res = _study_results("objects", dict(zip(names, (3, 5, 8, 6))))
    m, text = trends.objects_seen(res, "bevlab")
    assert verdict(m) == "holds" and "the better option: '+ object-aware rendering'" in text
    m, _ = trends.objects_seen(
        _study_results("objects", dict(zip(names, (3, 5, 4, 4.5)))), "bevlab"
    )
    assert verdict(m) == "does not hold"  # no option beats the default
    worse_layout = _study_results("objects", dict(zip(names, (3, 5, 8, 6))))
    best = worse_layout["objects"][2]
    t = tables.by_id("objects")
    best.values = [v if c in tables.OBJECTS else 28.0 for v, (_, c) in zip(best.values, t.columns)]
    m, _ = trends.objects_seen(worse_layout, "bevlab")
    assert verdict(m) == "does not hold"  # layout 2 points below the default's
    unmeasured = _study_results("objects", dict(zip(names[:3], (3, 5, 8))))
    m, text = trends.objects_seen(unmeasured, "bevlab")  # an option not run yet is left out
    assert verdict(m) == "holds" and f"not measured yet: '{names[3]}'" in text
    with pytest.raises(trends.Missing, match="every option"):
        trends.objects_seen(_study_results("objects", dict(zip(names[:2], (3, 5)))), "bevlab")


def test_the_matrix_prints_its_planned_time_before_it_starts(tmp_path):
    """Steps of each run to do (a recipe's: its stages'), each timed by the same job at
    another budget or seed in the store or the records, else by the same network on the
    same data in another mode, the rest at the median s/step of every timed run."""
    store, records = tmp_path / "runs", tmp_path / "records"

    def job(cfg, metrics=None, where=store):
        c = OmegaConf.create({"seed": 0, "paths": {"output_dir": str(tmp_path)}, **cfg})
        d = where / config_hash(c)
        d.mkdir(parents=True)
        if metrics:
            OmegaConf.save(c, d / "config.yaml")
            (d / "metrics.json").write_text(json.dumps(metrics))
        return matrix.Job(Run(d.name), [], c, runs.Run(c, d, records))

    def timed(s):
        return {"step": 4, "val/mIoU": 0.1, "time/step": s}

    plain = {"model": {"name": "a"}, "trainer": {"max_steps": 1000}}
    recipe = {"model": {"name": "b"}, "trainer": {"max_steps": 500}, "stages": {
              "pretrain": {"mode": "rendbev"}, "finetune": {"mode": "finetune",
              "trainer.max_steps": 200}}}  # fmt: skip
    todo = [job(plain), job(recipe), job({"model": {"name": "g"}, "trainer": {"max_steps": 100}})]
    assert [matrix.planned_steps(j) for j in todo] == [1000, 700, 100]
    assert matrix.planned_time(todo, matrix.StepTimes()) == (
        "planned: 3 runs, 1800 training steps (no finished run to time a step by yet)"
    )
    # plain at another budget and seed; the recipe's network supervised; two other jobs'
    # records; an untimed run; a bad one
    job({"model": {"name": "a"}, "trainer": {"max_steps": 4}, "seed": 1}, timed(3.0))
    job({"model": {"name": "b"}, "mode": "supervised", "trainer": {"max_steps": 4}}, timed(4.0))
    job({"model": {"name": "c"}, "trainer": {"max_steps": 4}}, timed(1.0), where=records)
    job({"model": {"name": "d"}, "trainer": {"max_steps": 4}}, timed(2.0), where=records)
    job({"model": {"name": "e"}, "trainer": {"max_steps": 4}}, {"step": 4, "val/mIoU": 0.1})
    (store / "broken").mkdir()
    (store / "broken" / "config.yaml").write_text("- not a mapping\n")
    times = matrix.step_times([store, records])
    assert sorted(times.every()) == [1.0, 2.0, 3.0, 4.0]
    assert matrix.planned_time(todo, times) == (  # 1000 x 3.0 + 700 x 4.0 + 100 x 2.5 s
        "planned: 3 runs, 1800 training steps: about 1h40m of training, evaluation not "
        "included (1 of 3 runs timed by the same job at another budget or seed, 1 by the "
        "same network on the same data, the rest at 2.50 s a step, the median of 4 timed runs)"
    )
    # another recipe sharing the pretraining plans its fine-tuning only; once the shared
    # stage has finished, neither recipe plans it
    other = recipe | {"stages": recipe["stages"] | {"finetune": {"mode": "finetune",
                      "trainer.max_steps": 300}}}  # fmt: skip
    todo.append(job(other))
    assert matrix.planned_time(todo, times).startswith(  # + 300 x 4.0 s
        "planned: 4 runs, 2100 training steps: about 2h00m of training"
    )
    pretrain = stage_config(todo[1].cfg, todo[1].cfg.stages.pretrain)
    job(OmegaConf.to_container(pretrain), timed(4.0) | {"step": 500})  # finished
    assert matrix.planned_time(todo, matrix.StepTimes()).startswith(
        "planned: 4 runs, 1600 training steps"
    )
    # after a density field, the RendBEV stage's key holds the field's checkpoint, as it
    # trains (jobs.recipe_stages): once that stage has finished, it is not planned
    bts = job({"model": {"name": "h"}, "trainer": {"max_steps": 50}, "stages": {
               "field": {"mode": "density"}, "pretrain": {"mode": "rendbev"},
               "finetune": {"mode": "finetune", "trainer.max_steps": 20}}})  # fmt: skip
    assert matrix.planned_steps(bts, set()) == 120
    (_, field), (_, pretrain), _ = recipe_stages(bts.cfg)
    assert pretrain.renderer.density.checkpoint == str(shared_checkpoint(field))
    job(OmegaConf.to_container(pretrain), timed(4.0) | {"step": 50})  # finished
    assert matrix.planned_steps(bts, set()) == 70
