"""Distributed data-parallel training on the CPU (gloo), slow: ``trainer=ddp_spawn`` with 2
spawned processes, and ``trainer=ddp`` under ``torchrun --nproc-per-node 2``. Each run
finishes, only rank 0 writes the run's outputs and prints its table, and the evaluation
after fit, scored across both processes, counts every val sample once and equals a
single-process evaluation of the same checkpoint."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers import run_script

ROOT = Path(__file__).resolve().parents[1]
CPU_DDP = ["trainer.accelerator=cpu", "trainer.devices=2", "trainer.precision=32-true",
           "trainer.threads=1", "trainer.deterministic=true", "trainer.progress_bar=false",
           "data.num_workers=0", "trainer.curve_every=0"]  # fmt: skip


def _common(tmp_path) -> list[str]:
    return ["profile=smoke", f"paths.output_dir={tmp_path / 'out'}",
            f"paths.cache_dir={tmp_path / 'cache'}"]  # fmt: skip


def _check_run(tmp_path, stdout: str) -> dict:
    """The run's outputs, once; its evaluation equals a single-process one."""
    (metrics_path,) = (tmp_path / "out").rglob("metrics.json")
    run = metrics_path.parent
    m = json.loads(metrics_path.read_text())
    assert m["step"] == 4
    assert stdout.count("val IoU (") == 1, stdout[-3000:]  # rank 0 prints the table
    counts = json.loads((run / "counts.json").read_text())["val"]
    single = run_script(
        "eval.py", *_common(tmp_path), f"ckpt_path={run / 'checkpoints' / 'last.ckpt'}",
        "trainer.progress_bar=false", "data.num_workers=0", f"hydra.run.dir={tmp_path / 'eval'}",
    )  # fmt: skip
    assert single.returncode == 0, single.stderr[-3000:]
    one = json.loads((tmp_path / "eval" / "metrics.json").read_text())
    alone = json.loads((tmp_path / "eval" / "counts.json").read_text())["val"]
    assert counts["samples"] == alone["samples"]  # no sample counted twice across processes
    assert counts["sequences"].keys() == alone["sequences"].keys()
    assert abs(m["val/mIoU"] - one["val/mIoU"]) < 1e-4, (m["val/mIoU"], one["val/mIoU"])
    return m


@pytest.mark.slow
def test_ddp_spawn_on_two_cpu_processes(tmp_path):
    r = run_script("train.py", "trainer=ddp_spawn", *CPU_DDP, *_common(tmp_path), timeout=1200)
    assert r.returncode == 0, r.stderr[-3000:]
    _check_run(tmp_path, r.stdout)


@pytest.mark.slow
def test_ddp_under_torchrun_on_two_cpu_processes(tmp_path):
    torchrun = shutil.which("torchrun", path=str(Path(sys.executable).parent))
    cmd = [torchrun, "--nproc-per-node", "2", "--master-port", "29517",
           str(ROOT / "src" / "train.py"), "trainer=ddp", *CPU_DDP, *_common(tmp_path)]  # fmt: skip
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stderr[-3000:]
    _check_run(tmp_path, r.stdout)


@pytest.mark.slow
def test_sigterm_to_one_torchrun_rank_checkpoints_and_the_rerun_resumes(tmp_path):
    """Lightning's own handler broadcasts from inside the signal handler and hangs when
    the signal reaches rank 1; bevlab's notes it and the ranks agree at the batch's end."""
    import os
    import signal
    import time

    torchrun = shutil.which("torchrun", path=str(Path(sys.executable).parent))
    cmd = [torchrun, "--nproc-per-node", "2", "--master-port", "29518",
           str(ROOT / "src" / "train.py"), "trainer=ddp", *CPU_DDP, *_common(tmp_path),
           "trainer.max_steps=60", "trainer.ckpt_every=5"]  # fmt: skip
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.time() + 600
    while not list((tmp_path / "out").rglob("last.ckpt")) and time.time() < deadline:
        time.sleep(0.5)
    kids = subprocess.run(["pgrep", "-P", str(p.pid)], capture_output=True, text=True).stdout
    rank1 = next(
        int(k) for k in kids.split()
        if b"LOCAL_RANK=1" in Path(f"/proc/{k}/environ").read_bytes().split(b"\0")
    )  # fmt: skip
    os.kill(rank1, signal.SIGTERM)
    out, _ = p.communicate(timeout=600)  # both ranks stop: no hang
    assert p.returncode != 0 and out.count("SIGTERM at step") == 1, out[-3000:]
    (ckpt,) = (tmp_path / "out").rglob("last.ckpt")
    import torch

    step = torch.load(ckpt, map_location="cpu", weights_only=False)["global_step"]
    assert 5 <= step < 60
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stderr[-3000:]
    (metrics,) = (tmp_path / "out").rglob("metrics.json")
    assert json.loads(metrics.read_text())["step"] == 60
