"""Interrupted training: SIGKILL and SIGTERM mid-run, then the same command resumes; a
process killed while writing metrics.json never leaves a torn file."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import lightning as L
import pytest
import torch

from tests.helpers import default_sigint

ROOT = Path(__file__).resolve().parents[2]
STEPS = 24  # smoke: 8 training samples, batch 2 -> 4 steps an epoch


def _cmd(tmp_path, out):
    return [
        sys.executable,
        str(ROOT / "src" / "train.py"),
        "profile=smoke",
        f"trainer.max_steps={STEPS}",
        "trainer.ckpt_every=4",
        f"paths.output_dir={out}",
        f"paths.cache_dir={tmp_path}/cache",
    ]


def _run_dir(out):
    return out / "runs"  # the run store: <out>/runs/<run key>


def _ckpt_step(out):
    ck = list(_run_dir(out).glob("*/checkpoints/last.ckpt"))
    if not ck:
        return -1
    try:
        return torch.load(ck[0], weights_only=True, map_location="cpu")["global_step"]
    except Exception:
        return -1


def _start_and_wait_for_checkpoint(tmp_path, out, min_step=4):
    p = subprocess.Popen(
        _cmd(tmp_path, out),
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        preexec_fn=default_sigint,
    )
    deadline = time.time() + 300
    while _ckpt_step(out) < min_step and p.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    assert p.poll() is None, "training finished before it could be interrupted"
    return p


def _metrics(out):
    return json.loads(next(_run_dir(out).glob("*/metrics.json")).read_text())


@pytest.mark.slow  # three training processes
def test_sigkill_then_rerun_continues_and_matches_an_uninterrupted_run(tmp_path):
    ref = tmp_path / "ref"
    r = subprocess.run(_cmd(tmp_path, ref), cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    out = tmp_path / "killed"
    p = _start_and_wait_for_checkpoint(tmp_path, out)
    p.send_signal(signal.SIGKILL)
    p.wait()
    resumed_from = _ckpt_step(out)
    assert 4 <= resumed_from < STEPS and resumed_from % 4 == 0
    r = subprocess.run(_cmd(tmp_path, out), cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "Restoring states from the checkpoint path" in r.stdout + r.stderr
    a, b = _metrics(ref), _metrics(out)
    assert b["step"] == STEPS
    for k in ("val/mIoU", "val/IoU/drivable_area", "val/IoU/car"):
        assert a[k] == b[k], f"{k}: uninterrupted {a[k]} vs resumed {b[k]}"


class SigtermAt(L.Callback):
    """Sends this process SIGTERM after a training step, as a cluster's scheduler would."""

    def __init__(self, step: int):
        self.step = step

    def on_train_batch_end(self, trainer, *args):
        if trainer.global_step == self.step:
            os.kill(os.getpid(), signal.SIGTERM)


def test_sigterm_saves_a_checkpoint_and_the_rerun_resumes(tmp_path, caplog):
    """In process (the command line's exit 143 is this SystemExit): bevlab's own handler
    notes the signal, training stops at that step's end with last.ckpt saved, and the same
    job resumes from it to its last step."""
    from bevlab.jobs import train
    from tests.helpers import smoke_cache, smoke_config

    run = tmp_path / "run"
    run.mkdir()
    cfg = smoke_config(
        tmp_path, ["trainer.max_steps=8", "trainer.ckpt_every=100"], cache=smoke_cache()
    )
    with pytest.raises(SystemExit) as stop:
        train(cfg, run, callbacks=[SigtermAt(3)])
    assert stop.value.code == 143 and "rerun the same command to resume" in caplog.text
    step = int(caplog.text.split("SIGTERM at step ")[1].split(":")[0])
    assert step in (3, 4)  # the step's end, or the next one's (the callbacks' order)
    assert torch.load(run / "checkpoints" / "last.ckpt", weights_only=True)["global_step"] == step
    assert not (run / "metrics.json").exists()
    assert train(cfg, run)["step"] == 8


@pytest.mark.slow  # two training processes; the in-process test above covers the handler
@pytest.mark.parametrize(
    "sig, code, word", [(signal.SIGTERM, 143, "SIGTERM"), (signal.SIGINT, 1, "interrupt")]
)
def test_sigterm_and_ctrl_c_save_a_checkpoint(tmp_path, sig, code, word):
    out = tmp_path / "term"
    p = _start_and_wait_for_checkpoint(tmp_path, out)
    p.send_signal(sig)
    stdout = p.communicate(timeout=120)[0]
    assert p.returncode == code, stdout[-2000:]
    assert f"{word} at step" in stdout and "rerun the same command" in stdout
    step = int(stdout.split(f"{word} at step ")[1].split(":")[0])
    assert _ckpt_step(out) == step >= 4
    r = subprocess.run(_cmd(tmp_path, out), cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and _metrics(out)["step"] == STEPS


WRITER = """
import json, sys
from pathlib import Path
from bevlab.formats.files import atomic_write_bytes  # what bevlab.jobs.records.write_json calls
path = Path(sys.argv[1])
big = {f"k{i}": [float(j) for j in range(200)] for i in range(2000)}
print("ready", flush=True)
while True:
    atomic_write_bytes(path, json.dumps(big, indent=1, sort_keys=True).encode())
"""


def test_a_process_killed_while_writing_metrics_leaves_no_torn_file(tmp_path):
    path = tmp_path / "metrics.json"
    for i in range(8):
        p = subprocess.Popen(
            [sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE, text=True
        )
        assert p.stdout.readline().strip() == "ready"
        time.sleep(0.2 + 0.07 * i)
        os.kill(p.pid, signal.SIGKILL)
        p.wait()
        if path.exists():
            assert len(json.loads(path.read_text())) == 2000
