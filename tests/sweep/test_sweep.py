"""The sweep driver: specs, grid sweeps through training, pruning, shared storages,
resuming after a kill, PostgreSQL."""

import csv
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import optuna
import pytest
import yaml

from bevlab.sweep.driver import run_sweep
from bevlab.sweep.report import write_report
from bevlab.sweep.spec import SPECS_DIR, SpecError, load_spec
from bevlab.sweep.storage import open_storage
from tests.helpers import default_sigint

ROOT = Path(__file__).resolve().parents[2]
TOY = "tests.sweep.toy:runner"


def _spec_file(tmp_path, name="toy", **spec):
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def _toy(tmp_path, name="toy", **kw):
    spec = {
        "runner": TOY,
        "params": {"x": {"type": "categorical", "choices": [1, 2, 3, 4]}},
        "objective": {"metric": "score", "direction": "maximize"},
        "sampler": {"name": "grid"},
        "output_dir": str(tmp_path / "out"),
    }
    spec.update(kw)
    return _spec_file(tmp_path, name, **spec)


def _log_lines(path):
    return path.read_text().split()[::2] if path.exists() else []


@pytest.mark.parametrize(
    "change, message",
    [
        (
            {"params": {"x": {"type": "float", "low": 1.0, "high": 1.0}}},
            "params.x: expected low < high",
        ),
        (
            {"params": {"x": {"type": "float", "low": 0.0, "high": 1.0, "log": True}}},
            "needs low > 0",
        ),
        ({"params": {"x": {"type": "categorical", "choices": [1, 1]}}}, "without duplicates"),
        ({"params": {"x": {"type": "uniform"}}}, "params.x.type"),
        ({"sampler": {"name": "cma"}}, "sampler.name"),
        ({"sampler": {"name": "tpe"}}, "n_trials: required"),
        ({"objective": {"metric": "score", "direction": "up"}}, "direction maximize|minimize"),
        ({"colour": "red"}, "unknown keys ['colour']"),
        (
            {
                "objective": [
                    {"metric": "a", "direction": "maximize"},
                    {"metric": "b", "direction": "minimize"},
                ],
                "pruner": {"name": "median"},
            },
            "cannot prune multi-objective",
        ),
    ],
)
def test_bad_specs_name_the_key(tmp_path, change, message):
    path = _toy(tmp_path, **change)
    with pytest.raises(
        SpecError, match=message.replace("[", r"\[").replace("]", r"\]").replace("|", r"\|")
    ):
        load_spec([f"sweep={path}"], tmp_path)


def test_params_on_the_command_line_replace_the_files(tmp_path):
    path = _toy(tmp_path)
    with pytest.raises(SpecError, match="'params' is empty"):
        load_spec([f"sweep={path}", "params={}"], tmp_path)
    spec, _ = load_spec([f"sweep={path}", "params={y: {choices: [5, 6]}}"], tmp_path)
    assert [p.name for p in spec.params] == ["y"]
    spec, _ = load_spec([f"sweep={path}", "params.x.choices=[7,8]"], tmp_path)  # a key: merged
    assert [(p.name, p.choices) for p in spec.params] == [("x", (7, 8))]


def test_a_parameter_the_config_lacks_is_refused_before_any_trial(tmp_path, capsys):
    """An unknown key failed every trial (one traceback each), exited 0 and spent the
    budget, so a rerun did nothing: the trials' config is checked first."""
    from bevlab.cli.sweep import main

    out = tmp_path / "out"
    path = _spec_file(
        tmp_path, "unknown",
        params={"model.no_such_key": {"type": "categorical", "choices": [1, 2]}},
        objective={"metric": "val/mIoU", "direction": "maximize"}, sampler={"name": "grid"},
        overrides=["profile=smoke", f"paths.output_dir={out}"], output_dir=str(out),
    )  # fmt: skip
    assert main([f"sweep={path}"]) == 2
    err = capsys.readouterr().err
    assert "refused before any trial" in err and "model.no_such_key" in err, err
    assert not out.exists() or not any(out.rglob("*"))  # no study, no trial


def _sweep_cli(*args):
    return subprocess.run(
        [sys.executable, str(ROOT / "src" / "sweep.py"), *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=120,
    )


@pytest.mark.parametrize(
    "storage, message",
    [
        ("postgresql+nodriver://x@127.0.0.1:1/db", "storage=postgresql+nodriver"),
        ("redis:/nowhere", "expected journal:<path> or a database URL"),
    ],
)
def test_a_bad_storage_url_is_one_line_and_exit_2(tmp_path, storage, message):
    r = _sweep_cli(f"sweep={_toy(tmp_path)}", f"storage={storage}")
    assert r.returncode == 2, r.stderr[-2000:]
    assert r.stderr.startswith("sweep: ") and message in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_a_read_only_output_folder_is_one_line_and_exit_2(tmp_path):
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o555)
    try:
        if os.access(out, os.W_OK):  # root ignores the mode bits: make it a read-only mount
            r = subprocess.run(["mount", "--bind", "-o", "ro", str(out), str(out)], check=False)
            if r.returncode != 0:
                pytest.skip("cannot make a read-only folder here")
        r = _sweep_cli(f"sweep={_toy(tmp_path, output_dir=str(out))}")
        assert r.returncode == 2, r.stderr[-2000:]
        assert r.stderr.startswith("sweep: ") and str(out) in r.stderr
        assert "Traceback" not in r.stderr
    finally:
        subprocess.run(["umount", str(out)], check=False, capture_output=True)
        out.chmod(0o755)


def test_unknown_sweep_lists_the_available_ones():
    with pytest.raises(SpecError, match="available: .*sequence_length"):
        load_spec(["sweep=nope"], SPECS_DIR)


def test_shipped_sweeps_parse():
    names = sorted(p.stem for p in (SPECS_DIR).glob("*.yaml"))
    assert {
        "sequence_length",
        "depth_noise",
        "pose_noise",
        "pv_labels",
        "finetune_splits",
        "viewpoints",
        "hparams",
    } <= set(names)
    for n in names:
        spec, _ = load_spec([f"sweep={n}"], SPECS_DIR)
        assert spec.budget() >= 2


@pytest.mark.slow
def test_grid_sweep_of_three_smoke_trainings(tmp_path):
    path = _spec_file(
        tmp_path,
        "grid3",
        overrides=[
            "profile=smoke",
            f"paths.output_dir={tmp_path}/out",
            f"paths.cache_dir={tmp_path}/cache",
        ],
        params={
            "ablation/offsets": {"type": "categorical", "choices": ["t", "t-1_t+1", "t-1_t+6"]}
        },
        objective={"metric": "val/mIoU", "direction": "maximize"},
        sampler={"name": "grid"},
        output_dir=str(tmp_path / "out"),
    )
    spec, _ = load_spec([f"sweep={path}"], tmp_path)
    study = run_sweep(spec)
    out = write_report(study, spec)
    rows = list(csv.DictReader((out / "trials.csv").open()))
    assert sorted(r["ablation/offsets"] for r in rows) == ["t", "t-1_t+1", "t-1_t+6"]
    assert all(r["state"] == "complete" and 0.0 <= float(r["val/mIoU"]) <= 1.0 for r in rows)
    assert len({r["run_dir"] for r in rows}) == 3
    assert all(
        t.user_attrs["step"] == 4 and t.user_attrs["train_minutes"] > 0 for t in study.trials
    )
    assert "| t-1_t+6 |" in (out / "trials.md").read_text()
    assert (out / "history.png").stat().st_size > 1000 and (out / "metric_vs_param.png").is_file()
    # rerun: the study is complete, nothing runs again
    n = len(study.trials)
    assert len(run_sweep(spec).trials) == n


def test_median_pruner_prunes_the_worst_trial(tmp_path, monkeypatch):
    monkeypatch.setenv("TOY_LOG", str(tmp_path / "log"))
    path = _toy(
        tmp_path,
        params={"x": {"type": "categorical", "choices": [1, 2, 3]}},
        pruner={"name": "median", "n_startup_trials": 2, "n_warmup_steps": 0},
    )
    spec, _ = load_spec([f"sweep={path}"], tmp_path)
    study = run_sweep(spec)
    states = [t.state for t in sorted(study.trials, key=lambda t: t.number)]
    # trial k reports (10 - k) * (step + 1): trial 2 is below the median at step 0
    assert states == [optuna.trial.TrialState.COMPLETE] * 2 + [optuna.trial.TrialState.PRUNED]
    assert list(study.trials[2].intermediate_values) == [0]


def test_a_crashing_trial_is_recorded_and_the_study_goes_on(tmp_path, monkeypatch):
    monkeypatch.setenv("TOY_LOG", str(tmp_path / "log"))
    path = _toy(
        tmp_path,
        objective={"metric": "no_such_metric", "direction": "maximize"},
        params={"x": {"type": "categorical", "choices": [1, 2]}},
    )
    spec, _ = load_spec([f"sweep={path}"], tmp_path)
    study = run_sweep(spec)
    assert [t.state.name for t in study.trials] == ["FAIL", "FAIL"]
    assert "no_such_metric" in study.trials[0].user_attrs["error"]


def test_a_sweep_whose_every_trial_failed_exits_non_zero(tmp_path, monkeypatch, capsys):
    """It exited 0 with nothing measured."""
    from bevlab.cli.sweep import main

    monkeypatch.setenv("TOY_LOG", str(tmp_path / "log"))
    path = _toy(
        tmp_path,
        objective={"metric": "no_such_metric", "direction": "maximize"},
        params={"x": {"type": "categorical", "choices": [1, 2]}},
    )
    assert main([f"sweep={path}"]) == 1
    err = capsys.readouterr().err
    assert "sweep: every trial failed (2); the first: " in err and "no_such_metric" in err


def _worker(spec_path, env, *args):
    return subprocess.Popen(
        [sys.executable, str(ROOT / "src" / "sweep.py"), f"sweep={spec_path}", *args],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        preexec_fn=default_sigint,
    )


def _env(tmp_path, sleep):
    return {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "TOY_LOG": str(tmp_path / "log"),
        "TOY_SLEEP": str(sleep),
    }


def _two_workers(tmp_path, storage):
    path = _toy(tmp_path, storage=storage, heartbeat_interval=1)
    env = _env(tmp_path, 0.1)
    procs = [_worker(path, env) for _ in range(2)]
    outs = [p.communicate(timeout=240)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs), "\n".join(outs)
    runs = (tmp_path / "log").read_text().split()
    xs, pids = runs[::2], runs[1::2]
    assert sorted(xs) == ["1.0", "2.0", "3.0", "4.0"], "a trial ran twice or not at all"
    study = optuna.load_study(study_name="toy", storage=open_storage(storage, tmp_path))
    assert (
        sorted(t.state.name for t in study.trials if "over_budget" not in t.user_attrs)
        == ["COMPLETE"] * 4
    )
    return set(pids)


def test_two_workers_share_a_journal_storage(tmp_path):
    pids = _two_workers(tmp_path, f"journal:{tmp_path}/journal.log")
    assert len(pids) == 2, "both workers should have run trials"


def test_killed_sweep_resumes_without_rerunning_finished_trials(tmp_path):
    path = _toy(
        tmp_path, heartbeat_interval=1, params={"x": {"type": "categorical", "choices": [1, 2, 3]}}
    )
    env = _env(tmp_path, 0.5)
    log = tmp_path / "log"
    p = _worker(path, env)
    deadline = time.time() + 120
    while len(_log_lines(log)) < 2 and time.time() < deadline:  # trial 0 done, trial 1 running
        time.sleep(0.1)
    p.send_signal(signal.SIGKILL)
    p.wait()
    first = _log_lines(log)
    assert len(first) == 2
    p = _worker(path, env)
    out = p.communicate(timeout=120)[0]
    assert p.returncode == 0, out
    assert "died" in out and "requeued" in out
    runs = _log_lines(log)
    assert runs.count(first[0]) == 1, "a finished trial ran again"
    assert sorted(set(runs)) == ["1.0", "2.0", "3.0"] and runs.count(first[1]) == 2


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def postgres(tmp_path):
    initdb, pg_ctl = shutil.which("initdb"), shutil.which("pg_ctl")
    if not (initdb and pg_ctl):
        pytest.skip("PostgreSQL (initdb, pg_ctl) is not installed")
    # outside pytest's private (0700) tmp tree: the server may run as another user
    data = Path(tempfile.mkdtemp(prefix="bevlab-pg-"))
    as_user = []
    if os.geteuid() == 0:  # PostgreSQL refuses to run as root
        shutil.chown(data, "postgres")
        as_user = ["runuser", "-u", "postgres", "--"]
    port = _free_port()
    subprocess.run(
        [*as_user, initdb, "-D", str(data), "-A", "trust", "-U", "postgres"],
        check=True,
        capture_output=True,
    )
    subprocess.run(
        [
            *as_user,
            pg_ctl,
            "-D",
            str(data),
            "-o",
            f"-p {port} -k {data} -h 127.0.0.1",
            "-w",
            "start",
            "-l",
            str(data / "log"),
        ],
        check=True,
        capture_output=True,
    )
    yield f"postgresql://postgres@127.0.0.1:{port}/postgres"
    subprocess.run(
        [*as_user, pg_ctl, "-D", str(data), "-m", "immediate", "stop"], capture_output=True
    )
    shutil.rmtree(data, ignore_errors=True)


def test_two_workers_share_a_postgresql_study(tmp_path, postgres):
    assert len(_two_workers(tmp_path, postgres)) >= 1


@pytest.mark.slow  # two training processes
def test_hydra_multirun_grid_trains_each_job_in_the_run_store(tmp_path):
    cmd = [
        sys.executable,
        str(ROOT / "src" / "train.py"),
        "-m",
        "ablation/offsets=t,t-1_t+1",
        "profile=smoke",
        f"paths.output_dir={tmp_path}/out",
        f"paths.cache_dir={tmp_path}/cache",
    ]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    runs = sorted((tmp_path / "out" / "runs").glob("*/metrics.json"))  # the run store
    assert len(runs) == 2
    offsets = sorted(
        str(
            yaml.safe_load((m.parent / "config.yaml").read_text())["ablation"]["targets"]["offsets"]
        )
        for m in runs
    )
    assert offsets == ["[-1, 0, 1]", "[0]"]


@pytest.mark.slow
def test_ctrl_c_requeues_the_running_trial(tmp_path):
    path = _toy(tmp_path, params={"x": {"type": "categorical", "choices": [1, 2]}})
    env = _env(tmp_path, 0.5)
    log = tmp_path / "log"
    p = _worker(path, env)
    deadline = time.time() + 120
    while len(_log_lines(log)) < 1 and time.time() < deadline:
        time.sleep(0.1)
    p.send_signal(signal.SIGINT)
    out = p.communicate(timeout=60)[0]
    assert p.returncode == 130 and "requeued" in out, out
    study = optuna.load_study(
        study_name="toy", storage=open_storage(None, tmp_path / "out" / "sweep" / "toy")
    )
    waiting = [t for t in study.trials if t.state.name == "WAITING"]
    assert len(waiting) == 1 and waiting[0].user_attrs["retry_of"] == 0
    p = _worker(path, env)
    assert p.wait(timeout=120) == 0
    assert sorted(set(_log_lines(log))) == ["1.0", "2.0"]


def test_multi_objective_study_and_its_pareto_plot(tmp_path, monkeypatch):
    monkeypatch.setenv("TOY_LOG", str(tmp_path / "log"))
    path = _toy(
        tmp_path,
        params={"x": {"type": "float", "low": 0.0, "high": 4.0}},
        objective=[
            {"metric": "score", "direction": "maximize"},
            {"metric": "x", "direction": "minimize"},
        ],
        sampler={"name": "random", "seed": 1},
        n_trials=3,
    )
    spec, _ = load_spec([f"sweep={path}"], tmp_path)
    study = run_sweep(spec)
    assert [t.state.name for t in study.trials] == ["COMPLETE"] * 3
    assert all(len(t.values) == 2 for t in study.trials)
    out = write_report(study, spec)
    assert (out / "pareto_front.png").stat().st_size > 1000
    assert "maximize `score`, minimize `x`" in (out / "trials.md").read_text()


def test_each_finished_trial_logs_a_progress_line(tmp_path, monkeypatch, caplog):
    """A sweep in a log file says after each trial its state, value, wall time, the
    trials done of the budget and the time left (issue 37, the newcomer's path)."""
    import logging

    monkeypatch.setenv("TOY_LOG", str(tmp_path / "log"))
    path = _toy(tmp_path, params={"x": {"type": "categorical", "choices": [1, 2]}})
    spec, _ = load_spec([f"sweep={path}"], tmp_path)
    with caplog.at_level(logging.INFO, logger="bevlab.sweep.driver"):
        run_sweep(spec)
    lines = [
        r.getMessage() for r in caplog.records if "trials of the budget done" in r.getMessage()
    ]
    assert len(lines) == 2, caplog.text
    assert re.match(r"\[sweep\] trial 0 complete \([0-9.]+\) in 0m\d\ds; 1/2 trials of the "
                    r"budget done, ETA 0m\d\ds", lines[0]), lines  # fmt: skip
    assert "2/2 trials of the budget done, ETA 0m00s" in lines[1]


def test_a_trial_whose_run_is_an_exported_record_is_not_trained_again(tmp_path, monkeypatch):
    """A fresh clone's sweep (sweep=quick_network) reuses the ladder runs committed under
    reports/runs instead of training them again."""
    import json

    import optuna

    from bevlab import runs
    from bevlab.runs import RECORDS
    from bevlab.sweep.trial import compose_train, train_trial

    monkeypatch.chdir(tmp_path)
    overrides = ["profile=smoke", "seed=3"]
    cfg = compose_train(overrides)
    record = RECORDS / runs.Run.of(cfg).key
    record.mkdir(parents=True)
    (record / "metrics.json").write_text(
        json.dumps({"step": 4, "val/mIoU": 0.25, "curve/train_minutes": 1.5})
    )
    runs.Run(cfg, record).save_config()
    monkeypatch.setattr("bevlab.jobs.train", lambda *a, **k: pytest.fail("trained again"))
    trial = optuna.trial.FixedTrial({})
    m = train_trial(trial, overrides, monitor=None)
    assert m["val/mIoU"] == 0.25
    assert trial.user_attrs["step"] == 4 and trial.user_attrs["train_minutes"] == 1.5
