"""Digests of bevlab's outputs, for the golden tests (``tests/test_golden.py``).

A digest is the SHA-256 of an output's bytes, or of a JSON output's result-defining
entries (without wall times, memory, the environment) in a canonical dump, or of a
checkpoint's weights (name, dtype, shape and bytes of every tensor, in name order).
``BEVLAB_UPDATE_GOLDEN=1`` rewrites ``tests/golden.json`` with what was measured instead
of comparing: do that only in a commit that says why results changed.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import torch

GOLDEN = Path(__file__).resolve().parent / "golden.json"
UPDATE = os.environ.get("BEVLAB_UPDATE_GOLDEN") == "1"
# metrics.json entries that describe the machine or the clock, not the result
NOT_RESULTS = ("environment", "wall_time_s", "peak_rss_mib", "curve/train_minutes")


def file_digests(root: Path) -> dict[str, str]:
    """Every file under ``root`` by its relative path: its bytes' SHA-256."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def combined(digests: dict[str, str]) -> str:
    return hashlib.sha256(json.dumps(digests, sort_keys=True).encode()).hexdigest()[:16]


def result_entries(data: dict) -> dict:
    """A metrics.json's entries without the machine's and the clock's (``NOT_RESULTS``,
    ``time/*``)."""
    return {k: v for k, v in data.items() if k not in NOT_RESULTS and not k.startswith("time/")}


def json_digest(data) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


def weights_digest(ckpt: Path) -> str:
    """The weights of a Lightning checkpoint (its ``state_dict``)."""
    state = torch.load(ckpt, map_location="cpu", weights_only=True)["state_dict"]
    h = hashlib.sha256()
    for name in sorted(state):
        t = state[name]
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).contiguous().view(torch.uint8).numpy().tobytes())
    return h.hexdigest()[:16]


def check(name: str, measured: dict, hint: str) -> None:
    """Compare ``measured`` with the pinned ``golden.json[name]`` (or pin it, with
    ``BEVLAB_UPDATE_GOLDEN=1``); AssertionError naming each entry that moved and ``hint``."""
    golden = json.loads(GOLDEN.read_text()) if GOLDEN.is_file() else {}
    if UPDATE:
        golden[name] = measured
        GOLDEN.write_text(json.dumps(golden, indent=1, sort_keys=True) + "\n")
        return
    pinned = golden.get(name)
    assert pinned is not None, f"{GOLDEN.name} pins no '{name}': run with BEVLAB_UPDATE_GOLDEN=1"
    moved = {
        k: (pinned.get(k), measured.get(k))
        for k in pinned | measured
        if pinned.get(k) != measured.get(k)
    }
    assert not moved, f"{name}: {moved} (pinned, measured); {hint}"
