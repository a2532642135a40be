"""Optuna storages (``bevlab.sweep.storage``): workers started together on a fresh SQLite
file all open it (issue 37, item 7: one died on ``table ... already exists``)."""

import subprocess
import sys

import pytest

OPEN = """
import sys, time
from pathlib import Path
from bevlab.sweep.storage import open_storage
start = float(sys.argv[2])
while time.time() < start:
    pass
open_storage(None, Path(sys.argv[1]))
"""


@pytest.mark.slow
def test_workers_started_together_on_a_fresh_sqlite_file_all_open_it(tmp_path):
    import time

    failures = []
    for attempt in range(3):
        study = tmp_path / f"study{attempt}"
        start = time.time() + 4  # every process imported optuna and waits for this instant
        procs = [
            subprocess.Popen(
                [sys.executable, "-c", OPEN, str(study), str(start)],
                stderr=subprocess.PIPE,
                text=True,
            )
            for _ in range(4)
        ]
        for p in procs:
            _, err = p.communicate(timeout=120)
            if p.returncode:
                failures.append(err.strip().splitlines()[-1])
    assert not failures, failures
