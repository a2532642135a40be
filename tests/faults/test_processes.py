"""Processes on a shared machine: a run directory is used by one process at a time (a
second one says which process holds it), and the world generator's workers die with
the process that started them."""

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from bevlab.jobs import train
from bevlab.run_lock import RunDirLocked, hold_run_dir
from tests.helpers import smoke_config

ROOT = Path(__file__).resolve().parents[2]


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ")[-1][0] != "Z"  # a zombie has exited
    except FileNotFoundError:
        return False


def _children(pid: int) -> list[int]:
    r = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True)
    return [int(p) for p in r.stdout.split()]


def test_a_second_run_in_the_same_directory_names_the_holder_and_exits(tmp_path):
    run_dir = tmp_path / "run"
    holder = _hold(run_dir)  # the first run
    try:
        with pytest.raises(RunDirLocked, match=f"{run_dir}: already in use by pid {holder.pid}"):
            train(smoke_config(tmp_path), run_dir)
    finally:
        holder.kill()
        holder.wait()
    assert not (run_dir / "checkpoints").exists() and not (run_dir / "csv").exists()
    assert not (run_dir / "metrics.json").exists() and not (tmp_path / "cache").exists()


def _hold(run_dir):
    """A process holding ``run_dir``'s lock until it is killed."""
    p = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(run_dir)], stdout=subprocess.PIPE, text=True
    )
    assert p.stdout.readline().strip() == "holding"
    return p


HOLDER = """
import sys, time
from bevlab.run_lock import hold_run_dir
with hold_run_dir(sys.argv[1]):
    print("holding", flush=True)
    time.sleep(600)
"""


def test_a_killed_holder_leaves_no_stale_lock(tmp_path):
    p = _hold(tmp_path)
    with pytest.raises(RunDirLocked, match=f"in use by pid {p.pid}"):
        with hold_run_dir(tmp_path):
            pass
    p.send_signal(signal.SIGKILL)
    p.wait()
    with hold_run_dir(tmp_path):
        pass


def test_a_shared_stage_waits_for_its_holder(tmp_path, caplog):
    p = _hold(tmp_path)
    threading.Timer(1.0, p.kill).start()
    t0 = time.time()
    with hold_run_dir(tmp_path, wait=True):
        waited = time.time() - t0
    p.wait()
    assert waited >= 0.9 and f"in use by pid {p.pid}" in caplog.text


def test_killing_the_generator_ends_its_workers(tmp_path):
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "bevlab.world.generate",
            "workers=2",  # quick sizes: minutes of work, so it is killed midway
            f"paths.cache_dir={tmp_path}/cache",
            f"paths.output_dir={tmp_path}/out",
        ],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 120
    workers: list[int] = []
    while len(workers) < 2 and time.time() < deadline and p.poll() is None:
        time.sleep(0.2)
        workers = _children(p.pid)
    assert len(workers) >= 2, "the generator started no worker processes"
    time.sleep(2)  # the workers are rendering
    p.send_signal(signal.SIGKILL)
    p.wait()
    deadline = time.time() + 20
    while any(_alive(w) for w in workers) and time.time() < deadline:
        time.sleep(0.2)
    left = [w for w in workers if _alive(w)]
    for w in left:
        os.kill(w, signal.SIGKILL)
    assert not left, f"workers {left} outlived the generator"


CHILD_OF_REPORT = """
import sys
from pathlib import Path
from bevlab.report.matrix import run_child
run_child([sys.executable, "-c", "import os, time; print(os.getpid(), flush=True); time.sleep(120)"],
          Path(sys.argv[1]))
"""


@pytest.mark.parametrize(
    "sig",
    [pytest.param(signal.SIGKILL, marks=pytest.mark.slow), signal.SIGTERM],
    ids=["kill", "term"],
)
def test_a_killed_report_leaves_no_training_child(tmp_path, sig):
    """issue 37, item 5: the report's training child (``matrix.run_child``) ends when the
    report is killed (SIGKILL or SIGTERM), not re-parented to init; its log is appended."""
    log = tmp_path / "train.log"
    log.write_text("an earlier attempt\n")
    p = subprocess.Popen([sys.executable, "-c", CHILD_OF_REPORT, str(log)], cwd=ROOT)
    deadline = time.time() + 60
    while len(log.read_text().splitlines()) < 3 and time.time() < deadline:
        time.sleep(0.1)
    lines = log.read_text().splitlines()
    assert lines[0] == "an earlier attempt" and lines[1].startswith("=== ")
    child = int(lines[2])
    p.send_signal(sig)
    p.wait()
    deadline = time.time() + 10
    while _alive(child) and time.time() < deadline:
        time.sleep(0.1)
    alive = _alive(child)
    if alive:
        os.kill(child, signal.SIGKILL)
    assert not alive, "the training child outlived the report"


def test_the_report_leaves_a_run_that_another_process_trains_alone(tmp_path):
    """issue 37, item 5: a report started while the run is trained elsewhere does not
    start it, truncate its train.log or write a report_run.json; it says the run is in use."""
    from omegaconf import OmegaConf

    from bevlab import runs
    from bevlab.report import matrix
    from bevlab.report.tables import Run

    run_dir = tmp_path / "runs" / "k"
    run_dir.mkdir(parents=True)
    (run_dir / "train.log").write_text("step 10/500 of the other process\n")
    cfg = OmegaConf.create({"trainer": {"max_steps": 4}})
    job = matrix.Job(Run("seq_t"), [], cfg, runs.Run(cfg, run_dir))
    lines: list[str] = []
    with hold_run_dir(run_dir):
        status = matrix.run_all({job.run: job}, echo=lines.append)
    assert status == {job.run: "in use"}
    assert "not started" in lines[-1] and "already in use by pid" in lines[-1]
    assert (run_dir / "train.log").read_text() == "step 10/500 of the other process\n"
    assert not (run_dir / "report_run.json").exists()


SIGTERM_IN_EVALUATION = """
import os, signal
import lightning as L
import torch
from bevlab.lit.callbacks import StopOnSigterm

class Scorer(L.LightningModule):
    def __init__(self):
        super().__init__()
        self.seen = 0
    def predict_step(self, batch, batch_idx):
        self.seen += 1
        if batch_idx == 1:
            os.kill(os.getpid(), signal.SIGTERM)  # a scheduler's pre-emption mid-evaluation

from bevlab.jobs.evaluation import run_predict

class Job:
    class trainers:
        spawned = False

m = Scorer()
trainer = L.Trainer(accelerator="cpu", logger=False, enable_progress_bar=False,
                    enable_checkpointing=False, callbacks=[StopOnSigterm()])
try:
    run_predict(Job, m, torch.utils.data.DataLoader(torch.zeros(10, 1)), trainer)
finally:
    print("batches", m.seen, flush=True)
"""


@pytest.mark.slow
def test_sigterm_during_the_evaluation_stops_it_with_143():
    """issue 37, item 10: Lightning's predict loop ran to its end after a SIGTERM and the
    job exited 0; now the evaluation stops at the end of that batch and exits 143."""
    r = subprocess.run([sys.executable, "-c", SIGTERM_IN_EVALUATION], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 143, r.stderr[-2000:]
    assert "batches 2" in r.stdout
