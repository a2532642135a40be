"""Helpers shared by the tests: smoke configs and the session's smoke cache, running
bevlab in subprocesses and through its entry points, hand-made finished runs."""

import json
import signal
from pathlib import Path

import numpy as np


def default_sigint() -> None:
    """``preexec_fn`` for subprocesses that a test interrupts: a background shell (e.g. CI)
    starts its jobs with SIGINT ignored, and Python then installs no KeyboardInterrupt
    handler."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


SMOKE_CACHE: Path | None = None  # set by tests/conftest.py for the session


def smoke_cache() -> str:
    """The session's shared smoke-world cache (``tests/conftest.py``)."""
    assert SMOKE_CACHE is not None, "tests/conftest.py sets the smoke cache per session"
    return str(SMOKE_CACHE)


def smoke_config(tmp, overrides=(), cache=None):
    """The training config on the ``smoke`` profile, writing under ``tmp`` (outputs) and
    ``cache`` (the synthetic datasets; default ``tmp/cache``)."""
    from bevlab.sweep.trial import compose_train

    return compose_train(
        [
            "profile=smoke",
            f"paths.output_dir={tmp}/out",
            f"paths.cache_dir={cache or f'{tmp}/cache'}",
            *overrides,
        ]
    )


def run_script(script: str, *args: str, timeout: int = 600):
    """``python src/<script> <args>`` from the repository root, as a user types it; the
    finished process with its text output."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    cmd = [sys.executable, str(root / "src" / script), *args]
    return subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=timeout)


def refused(capsys, argv: list[str], pattern: str) -> str:
    """``python -m bevlab.data.prepare`` refuses ``argv``: exit 2 and one stderr line that
    matches ``pattern`` (no traceback); the line."""
    import re

    from bevlab.data.prepare import main

    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(pattern, err), err
    return err


def run_entry(entry: str, args: list[str], monkeypatch, capsys) -> tuple[int, str, str]:
    """``bevlab-<entry> <args>`` in this process, as its console script calls it (its Hydra
    main reads ``sys.argv``): the exit status, stderr and stdout. ``tests/test_packaging.py`` runs
    the installed scripts themselves."""
    import importlib
    import sys

    main = importlib.import_module(f"bevlab.cli.{entry}").main
    monkeypatch.setattr(sys, "argv", [f"bevlab-{entry}", *args])
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    capsys.readouterr()
    code = 0
    try:
        main()
    except SystemExit as e:
        code = e.code
    captured = capsys.readouterr()
    return code, captured.err, captured.out


def twin_sources(tmp_path):
    """The report's data sources with no real dataset present (under ``tmp_path``): each
    thesis dataset's synthetic twin, and the synthetic world's own study."""
    from bevlab.report import matrix

    return {
        d: matrix.data_source(d, (f"paths.data_dir={tmp_path}/none",))
        for d in ("nuscenes", "kitti360", "vssim", "synthetic_nuscenes")
    }


def finished_run(cfg, steps, seed, per_seq_iou, minutes=1.0, ipm=None):
    """A hand-made finished run of ``cfg`` at ``steps``/``seed`` in its run store (a budget
    ladder's rung, ``report.ladder``): one class, each sequence's counts
    giving IoU ``per_seq_iou[i]`` on 1000 true cells (TP + FN), no false positives; with
    ``ipm``, the IPM baseline's counts too, built the same way."""
    from bevlab import runs
    from bevlab.report import ladder

    run = runs.Run.of(ladder.at_budget(cfg, steps, seed))
    run.path.mkdir(parents=True)

    def block(values):
        seqs = {f"s{i}": [[1000 * v], [0.0], [1000 * (1 - v)]] for i, v in enumerate(values)}
        return {"classes": ["road"], "samples": 8, "sequences": seqs}

    counts = {"val": block(per_seq_iou)} | ({"baseline/IPM": block(ipm)} if ipm else {})
    (run.path / "counts.json").write_text(json.dumps(counts))
    m = {"step": steps, "val/mIoU": float(np.mean(per_seq_iou)), "curve/train_minutes": minutes}
    (run.path / "metrics.json").write_text(json.dumps(m))
    run.save_config()
