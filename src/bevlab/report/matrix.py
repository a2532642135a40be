"""The run matrix of reproduce-tables: the unique training jobs of the tables, their data
source, their stable directories, and running them one after the other.

A job is a run of the run store (``bevlab.runs``: ``<outputs>/runs/<run key>``, the key
being the hash of the composed, resolved config), so a run that ``bevlab-train``, a sweep or
an earlier report finished is reused, an interrupted one resumes from its last checkpoint,
and a changed config (code, profile, overrides) gets a new key: only what changed reruns. A
run whose exported record (``<reports>/runs/<run key>/``, committed) matches is reused
without training, so a fresh clone rebuilds the tables from the records; each run the
report finishes or finds finished is exported there. Each job runs ``bevlab-train``
(``python -m bevlab.cli.train``) in a child process (the command a user would type) that
ends with the report, its output appended to ``train.log``; a run another process trains
now is left alone; ``report_run.json`` records the command, exit status, wall time,
peak resident memory of the child and the hardware.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import signal
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from omegaconf import DictConfig

from bevlab import runs
from bevlab.config import config_hash, result_defining, short_hash
from bevlab.console import format_duration
from bevlab.formats.files import atomic_write_bytes
from bevlab.jobs import environment
from bevlab.jobs.stages import SHARED_MODES, recipe_stages
from bevlab.lifetime import die_with_parent
from bevlab.report.budgets import with_budgets
from bevlab.report.ladder import at_budget
from bevlab.report.tables import Run, Table, seeded
from bevlab.run_lock import RunDirLocked, hold_run_dir
from bevlab.sweep.trial import compose_train

TRAIN_COMMAND = [sys.executable, "-m", "bevlab.cli.train"]  # bevlab-train
PROFILES = ("smoke", "quick", "full")
log = logging.getLogger(__name__)
NAMES = {"nuscenes": "nuScenes", "kitti360": "KITTI-360", "vssim": "VS-Sim"}


@dataclass(frozen=True)
class DataSource:
    dataset: str  # the thesis' dataset: nuscenes | kitti360 | vssim, or synthetic_<name>
    overrides: tuple[str, ...]  # () for the real data, else ("dataset=synthetic_<name>",)
    caption: str


def data_source(dataset: str, overrides: tuple[str, ...] = ()) -> DataSource:
    """The real dataset when its root (``dataset.root``) is present, otherwise its
    synthetic twin; the caption says which and why. ``synthetic_<name>``: a
    study of the synthetic world only (its recipes name their dataset)."""
    if dataset.startswith("synthetic_"):
        name = NAMES[dataset.removeprefix("synthetic_")]
        return DataSource(
            dataset, (), f"synthetic {name}-like world (a study the world alone allows)"
        )
    cfg = compose_train([f"dataset={dataset}", *overrides])
    root, name = Path(cfg.dataset.root), NAMES[dataset]
    twin = (f"dataset=synthetic_{dataset}",)
    if root.is_dir():
        return DataSource(dataset, (), f"real {name} ({cfg.dataset.root})")
    return DataSource(
        dataset, twin, f"synthetic {name}-like world (no {name} at {cfg.dataset.root})"
    )


@dataclass
class Job:
    run: Run
    overrides: list[str]  # everything after bevlab-train
    cfg: DictConfig
    stored: runs.Run  # its directory in the run store and its record
    tables: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return " ".join([f"+experiment={self.run.experiment}", *self.run.overrides])

    @property
    def command(self) -> str:
        """The command that trains the job as the matrix does (its data source's and budgets'
        overrides included): a run launched by hand with it gets the matrix's run key."""
        return " ".join(["bevlab-train", *self.overrides])

    @property
    def run_dir(self) -> Path:
        """Where the run's result is read from: its directory in the store, or its exported
        record when only that holds one."""
        return self.stored.finished_dir() or self.stored.path

    def metrics(self) -> dict | None:
        """The run's checked ``metrics.json`` (``runs.Run.metrics``), or None
        (``metrics_problem`` says why)."""
        return self.stored.metrics()

    def metrics_problem(self) -> str | None:
        """Why the run has no usable metrics: "missing", or the file and its problems."""
        return None if self.stored.finished_dir() is not None else self.stored.problem()

    def record(self) -> dict | None:
        f = self.run_dir / "report_run.json"
        return json.loads(f.read_text()) if f.is_file() else None

    def stage_costs(self) -> dict[str, tuple[float, float | None]]:
        """What training the run took, from its ``metrics.json``: each stage's (wall seconds
        of its fit and evaluation, peak RSS in MiB or None), keyed by the stage's directory
        in the store (``stages.json``; a shared stage's is its own run's, so a pretraining
        that several recipes reuse has one key); a run of one stage: its directory's name.
        A stage without a wall time (a pretraining given by path, trained elsewhere) is left
        out; ``{}`` before the run finished."""
        m = self.metrics() or {}
        stages = runs.read_stages(self.run_dir)  # metrics keys <stage>/wall_time_s, ...
        where = {f"{n}/": rel for n, rel in stages.items()} or {"": self.run_dir.name}
        return {
            rel: (m[f"{pre}wall_time_s"], m.get(f"{pre}peak_rss_mib"))
            for pre, rel in where.items()
            if f"{pre}wall_time_s" in m
        }


def plan(
    tables: list[Table],
    profile: str,
    sources: dict[str, DataSource],
    extra: tuple[str, ...] = (),
    seeds: dict[str, int] | None = None,
    records: Path | None = None,
) -> dict[Run, Job]:
    """The unique jobs of ``tables`` (a run shown by several tables is one job), in order;
    a table's runs are trained with ``seeds[table id]`` seeds (default 1): seed k > 0 is
    the run with ``seed=k`` (``tables.seeded``); ``records``: the folder of exported run
    records to reuse and export to. The quick matrix trains each run and recipe stage for
    its kind's budget (``report.budgets``) unless ``extra`` sets ``trainer.max_steps``."""
    if profile not in PROFILES:
        raise ValueError(f"PROFILE: expected one of {PROFILES}, got '{profile}'")
    jobs: dict[Run, Job] = {}
    for t in tables:
        for row in t.rows:
            if row.run is None:
                continue
            for k in range((seeds or {}).get(t.id, 1)):
                run = seeded(row.run, k)
                if run not in jobs:
                    ds = sources[row.dataset or t.dataset]
                    overrides = [
                        f"+experiment={run.experiment}",
                        *ds.overrides,
                        f"profile={profile}",
                        *run.overrides,
                        *extra,
                    ]
                    if profile == "quick" and not sets_budget(extra):
                        at = 2 + len(ds.overrides)  # after the profile: the run's own win
                        overrides = with_budgets(overrides, at)
                    cfg = compose_train(overrides)
                    jobs[run] = Job(run, overrides, cfg, runs.Run.of(cfg, records))
                if t.id not in jobs[run].tables:
                    jobs[run].tables.append(t.id)
    return jobs


def sets_budget(overrides: tuple[str, ...]) -> bool:
    """Whether the command-line ``overrides`` set ``trainer.max_steps`` themselves."""
    return any(o.split("=", 1)[0].lstrip("+~") == "trainer.max_steps" for o in overrides)


def hardware() -> str:
    """The runs table's one-line summary of ``environment()``'s hardware."""
    hw = environment()["hardware"]
    cpu = f"{hw['cpu_cores']} CPU cores ({hw['machine']})"
    return f"{hw['gpus'][0]}, {cpu}" if hw["gpus"] else cpu


def run_child(cmd: list[str], log: Path) -> int:
    """Run ``cmd`` with its output appended to ``log``; the child ends with this process
    (SIGTERM when this one dies, however: ``lifetime.die_with_parent``, so a killed report
    leaves no training behind; the child saves a checkpoint and a rerun resumes it)."""
    with open(log, "a") as out:
        out.write(f"=== {time.strftime('%Y-%m-%d %H:%M:%S')}: {' '.join(cmd)}\n")
        out.flush()
        return subprocess.call(
            cmd,
            stdout=out,
            stderr=subprocess.STDOUT,
            preexec_fn=functools.partial(die_with_parent, os.getpid(), signal.SIGTERM),
        )


def execute(job: Job) -> dict:
    """Train ``job`` in a child process; returns (and saves) its ``report_run.json``.
    ``RunDirLocked`` when another process trains it now (its log and record untouched)."""
    path = job.stored.path
    with hold_run_dir(path):  # in use by another process: refused before any file changes
        pass
    cmd = [*TRAIN_COMMAND, *job.overrides, f"hydra.run.dir={path}", "trainer.progress_bar=false"]
    t0 = time.time()
    returncode = run_child(cmd, path / "train.log")
    # the run's own high-water mark (each stage's, in its metrics.json): the ru_maxrss of
    # a child also counts this process' memory at the fork
    peaks = [v for k, v in (job.metrics() or {}).items() if k.endswith("peak_rss_mib")]
    rec = {
        "command": job.command,
        "returncode": returncode,
        "wall_time_s": round(time.time() - t0, 1),
        "peak_rss_mib": max(peaks) if peaks else None,
        "hardware": hardware(),
        "environment": environment(),  # git commit, package versions, hardware
        "finished": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    atomic_write_bytes(path / "report_run.json", json.dumps(rec, indent=1).encode())
    return rec


def log_tail(job: Job, lines: int = 6) -> str:
    f = job.stored.path / "train.log"
    if not f.is_file():
        return ""
    return "\n".join(f.read_text(errors="replace").splitlines()[-lines:])


def planned_steps(job: Job, counted: set[str] | None = None) -> int:
    """The training steps of a job: its ``trainer.max_steps``, or its stages' (each stage
    may set its own). With ``counted`` (the run keys of the shared stages planned so far,
    updated), a stage that recipes share counts only if no job before counted it and it
    has not finished in the store or the records."""
    stages = job.cfg.get("stages")
    if not stages:
        return int(job.cfg.trainer.max_steps)
    steps = 0
    for _, stage in recipe_stages(job.cfg):
        if counted is not None and stage.mode in SHARED_MODES:
            shared = runs.Run.of(stage, job.stored.records)  # where train_recipe trains it
            key = shared.key
            if key in counted or shared.finished_dir() is not None:
                continue
            counted.add(key)
        steps += int(stage.trainer.max_steps)
    return steps


def job_family(cfg: DictConfig) -> str:
    """The run key of ``cfg`` with its budget and seed left out: the same job at another
    ``trainer.max_steps`` or ``seed`` (``ladder.at_budget``), whose step time is this one's."""
    return config_hash(at_budget(cfg, 0, 0))


# what a training step's cost depends on besides its mode and recipe
NETWORK_KEYS = ("model", "net", "dataset", "data")


def network_family(cfg: DictConfig) -> str:
    """The hash of ``cfg``'s network and data (``NETWORK_KEYS``), whatever it trains them
    for: the same network on the same data in another mode or recipe, whose step time is
    this one's give or take its rendering."""
    d = result_defining(cfg)
    return short_hash(json.dumps({k: d.get(k) for k in NETWORK_KEYS}, sort_keys=True, default=str))


@dataclass
class StepTimes:
    """Seconds a step (``time/step``) of finished runs, by ``job_family`` and by
    ``network_family``."""

    by_job: dict[str, list[float]] = field(default_factory=dict)
    by_network: dict[str, list[float]] = field(default_factory=dict)

    def add(self, cfg: DictConfig, seconds: float) -> None:
        self.by_job.setdefault(job_family(cfg), []).append(seconds)
        self.by_network.setdefault(network_family(cfg), []).append(seconds)

    def every(self) -> list[float]:
        return [s for family in self.by_job.values() for s in family]


def step_times(folders: list[Path]) -> StepTimes:
    """The step times of every finished run in ``folders`` (run stores and records
    folders: ``<folder>/<run key>/``); a run without a readable config or a checked
    ``metrics.json`` with its step time is left out."""
    times = StepTimes()
    seen: set[str] = set()
    for folder in folders:
        for config in sorted(folder.glob("*/config.yaml")):
            if config.parent.name in seen:
                continue  # a run both in the store and in the records
            try:
                run = runs.Run.at(config.parent)
                metrics = run.metrics()
            except (ValueError, OSError) as e:
                log.debug("%s: not used to time a step (%s)", config.parent, e)
                continue
            if metrics and "time/step" in metrics:
                seen.add(config.parent.name)
                times.add(run.cfg, float(metrics["time/step"]))
    return times


def planned_time(todo: list[Job], times: StepTimes) -> str:
    """The matrix's plan before it starts: its runs and steps, and their training time,
    each run's steps at the median step time of the same job at other budgets or seeds,
    else of the same network on the same data (another mode or recipe), else of every
    timed run; without a time when no run is timed."""
    counted: set[str] = set()
    todo_steps = [planned_steps(j, counted) for j in todo]  # a shared stage once
    plan = f"planned: {len(todo)} runs, {sum(todo_steps)} training steps"
    every = times.every()
    if not every:
        return plan + " (no finished run to time a step by yet)"
    fallback = statistics.median(every)
    seconds, same_job, same_network = 0.0, 0, 0
    for j, steps in zip(todo, todo_steps):
        own = times.by_job.get(job_family(j.cfg))
        network = None if own else times.by_network.get(network_family(j.cfg))
        same_job += own is not None
        same_network += network is not None
        seconds += steps * statistics.median(own or network or [fallback])
    return (
        f"{plan}: about {format_duration(seconds)} of training, evaluation not included "
        f"({same_job} of {len(todo)} runs timed by the same job at another budget or seed, "
        f"{same_network} by the same network on the same data, the rest at {fallback:.2f} s "
        f"a step, the median of {len(every)} timed runs)"
    )


def run_all(jobs: dict[Run, Job], train: bool = True, echo=print) -> dict[Run, str]:
    """Run every unfinished job in order (one line per start and finish, with the ETA of
    the matrix); a failed job is reported and the matrix goes on. Returns each job's
    status: ``done``, ``reused``, ``failed``, ``in use`` (another process trains it now)
    or ``not run yet`` (``train=False``)."""
    status: dict[Run, str] = {}
    todo = []
    for j in jobs.values():
        problem = j.metrics_problem()
        if problem is None:
            status[j.run] = "reused"
            export(j)
            continue
        todo.append(j)
        if problem != "missing":
            echo(f"[report] bad metrics, {'trained again' if train else 'not used'}: {problem}")
    echo(f"[report] {len(jobs)} runs: {len(jobs) - len(todo)} finished before, {len(todo)} to run")
    if todo:
        folders = {j.stored.path.parent for j in todo} | {j.stored.records for j in todo}
        times = step_times(sorted(f for f in folders if f is not None))
        echo(f"[report] {planned_time(todo, times)}")
    spent: list[float] = []
    for i, job in enumerate(todo, 1):
        if not train:
            status[job.run] = "not run yet"
            continue
        eta = (
            f", ETA of the matrix {format_duration(sum(spent) / len(spent) * (len(todo) - i + 1))}"
            if spent
            else ""
        )
        echo(
            f"[report] run {i}/{len(todo)} started: {job.name} (tables {', '.join(job.tables)}{eta})"
        )
        try:
            rec = execute(job)
        except RunDirLocked as e:
            status[job.run] = "in use"
            echo(f"[report] run {i}/{len(todo)} not started: {e}")
            continue
        spent.append(rec["wall_time_s"])
        problem = job.metrics_problem()
        ok = rec["returncode"] == 0 and problem is None
        status[job.run] = "done" if ok else "failed"
        if ok:
            export(job)
        why = f"exit {rec['returncode']}" if rec["returncode"] else f"metrics: {problem}"
        echo(
            f"[report] run {i}/{len(todo)} {'finished' if ok else 'FAILED'}: {job.name} in "
            f"{format_duration(rec['wall_time_s'])}"
            + ("" if ok else f" ({why}; {job.stored.path / 'train.log'}):\n{log_tail(job)}")
        )
    return status


def export(job: Job) -> None:
    """Export a finished run's record (``runs.Run.export``) unless it is one already, or
    the report keeps none."""
    if job.stored.records is not None and job.run_dir == job.stored.path:
        job.stored.export()
