"""Plain ``pytest`` (no ``-m``, as ``pytest -k kitti`` is typed) is the fast suite: the
slow tests (here the full-size KITTI-360 training, 25+ minutes at 14 GB) and the GPU tests
are deselected by pyproject's ``addopts``; ``-m ""`` selects every test (``make test-all``)."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _collect(*args: str) -> str:
    cmd = [sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider"]
    done = subprocess.run(
        [*cmd, *args, "tests/test_full_size.py"], cwd=ROOT, capture_output=True, text=True
    )
    return done.stdout


def test_plain_pytest_leaves_out_the_slow_tests_and_make_test_all_selects_them():
    assert "no tests collected (6 deselected)" in _collect()
    assert "6 tests collected" in _collect("-m", "")
