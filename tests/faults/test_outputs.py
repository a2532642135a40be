"""Output files on a full disk and on a shared machine: a failed write leaves nothing
behind and says, in one line, which folder is full and how much the file needs; every
file bevlab writes has the mode the process' umask gives (others may read results)."""

import contextlib
import json
import os
import shutil
import stat
import subprocess
from pathlib import Path

import numpy as np
import pytest

from bevlab.formats.files import DiskFullError, atomic_write_bytes
from bevlab.jobs import train
from tests.helpers import run_entry, smoke_cache, smoke_config


@contextlib.contextmanager
def small_disk(path: Path, size: str):
    """A tmpfs of ``size`` mounted at ``path`` (root on Linux; skipped elsewhere)."""
    path.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small file system here: {r.stderr.decode().strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def test_a_full_disk_at_a_checkpoint_leaves_nothing_and_says_so_in_one_line(
    tmp_path, monkeypatch, capsys
):
    # the smoke model's checkpoint is about 37 MB: it cannot fit in 20 MB
    with small_disk(tmp_path / "out", "20m") as out:
        args = ["profile=smoke", "trainer.max_steps=2", f"paths.output_dir={out}",
                f"paths.cache_dir={smoke_cache()}"]  # fmt: skip
        code, err, _ = run_entry("train", args, monkeypatch, capsys)
        assert code == 2, err[-3000:]
        (run,) = out.glob("runs/*")
        line = f"train: {run}/checkpoints: no space left on the device for last.ckpt (needs about "
        assert line in err and "MiB free" in err, err[-3000:]
        assert "Traceback" not in err
        for attempt in ("first", "rerun"):  # the rerun meets the same, not a disk kept full
            assert list((run / "checkpoints").iterdir()) == [], f"{attempt}: a partial checkpoint"
            used = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
            assert used < 1_000_000, f"{attempt}: {used} bytes left on the small disk"
            if attempt == "first":
                cfg = smoke_config(tmp_path, ["trainer.max_steps=2"], cache=smoke_cache())
                with pytest.raises(DiskFullError, match="no space left on the device for last"):
                    train(cfg, run)


def test_a_full_disk_at_a_small_file_leaves_nothing(tmp_path):
    with small_disk(tmp_path / "disk", "1m") as disk:
        (disk / "filler").write_bytes(b"x" * (1024 * 1024 - 8192))
        with pytest.raises(DiskFullError, match=f"{disk}: no space left on the device for m.json"):
            atomic_write_bytes(disk / "m.json", b"y" * 200_000)
        assert sorted(p.name for p in disk.iterdir()) == ["filler"]


def test_results_get_the_umask_mode_not_0600(tmp_path):
    old = os.umask(0o022)
    try:
        run = tmp_path / "r"
        train(smoke_config(tmp_path, ["trainer.max_steps=2"], cache=smoke_cache()), run)
        for name in ("metrics.json", "class_weights.json", "checkpoints/last.ckpt"):
            mode = stat.S_IMODE((run / name).stat().st_mode)
            assert mode == 0o644, f"{name}: {oct(mode)}"
        os.umask(0o077)  # a private umask is respected too
        atomic_write_bytes(tmp_path / "private.json", json.dumps({}).encode())
        assert stat.S_IMODE((tmp_path / "private.json").stat().st_mode) == 0o600
    finally:
        os.umask(old)


def test_a_full_disk_keeps_the_previous_reports_tables_and_figures(tmp_path):
    """The report's CSVs, tables.md and PNGs are written atomically: a full disk stops the
    report (one line) and leaves the previous report's files as they were."""
    import matplotlib.pyplot as plt

    from bevlab.report.figures import save_figure
    from bevlab.report.write import write_csv

    with small_disk(tmp_path / "disk", "1m") as disk:
        write_csv(disk / "table.csv", ["method", "mIoU"], [["RendBEV", "12.3"]])
        fig = plt.figure(figsize=(2, 2))
        save_figure(fig, disk / "figure.png")
        old = {p.name: p.read_bytes() for p in disk.iterdir()}
        (disk / "filler").write_bytes(b"x" * (shutil.disk_usage(disk).free - 4096))
        with pytest.raises(DiskFullError, match="no space left on the device for table.csv"):
            write_csv(disk / "table.csv", ["method", "mIoU"], [["RendBEV", "9" * 100_000]])
        big = plt.figure(figsize=(8, 8))
        big.gca().imshow(np.random.default_rng(0).random((400, 400)))
        with pytest.raises(DiskFullError, match="no space left on the device for figure.png"):
            save_figure(big, disk / "figure.png")
        plt.close("all")
        assert {p.name: p.read_bytes() for p in disk.iterdir() if p.name != "filler"} == old
