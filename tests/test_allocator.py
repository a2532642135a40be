import json
import resource
import subprocess
import sys
from pathlib import Path

import torch

from bevlab.allocator import keep_freed_memory
from bevlab.config import config_hash
from bevlab.sweep.trial import compose_train


def faults_per_step(steps: int = 8, mib: tuple[int, ...] = (40, 56, 48)) -> list[int]:
    """Minor page faults of each of ``steps`` steps that allocate, use and free tensors of
    ``mib`` MiB (all above glibc's largest mmap threshold, as a RendBEV step's are)."""
    faults = []
    for _ in range(steps):
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        for m in mib:
            x = torch.ones(m * 2**18)
            y = x * 2
            del x, y
        faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
    return faults


def default_then_kept() -> None:
    """In a fresh process: the faults with glibc's default allocator, then kept."""
    default = faults_per_step()
    applied = keep_freed_memory()
    print(json.dumps({"default": default, "applied": applied, "kept": faults_per_step()}))


def test_kept_memory_is_reused_without_page_faults():
    code = "from tests.test_allocator import default_then_kept; default_then_kept()"
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=root
    )
    r = json.loads(out.stdout)
    assert r["applied"]  # Linux with glibc, as the CI machines
    pages = 2 * (40 + 56 + 48) * 2**20 // resource.getpagesize()  # two tensors of each size
    assert min(r["default"][1:]) > pages // 2  # glibc maps (and the kernel zeroes) fresh pages
    # the heap grows in the first steps (and again now and then, fragmented by small
    # allocations), then serves the steps from memory it has mapped already
    assert sum(r["kept"][1:]) < sum(r["default"][1:]) / 5


def test_allocator_setting_does_not_change_the_run():
    on = compose_train(["profile=smoke"])
    off = compose_train(["profile=smoke", "trainer.keep_freed_memory=false"])
    assert on.trainer.keep_freed_memory is True
    assert config_hash(on) == config_hash(off)
