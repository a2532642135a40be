import json
import resource
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from bevlab.allocator import keep_freed_memory, release_freed_memory
from bevlab.bench.timing import rss_mib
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
    """In a fresh process: the faults with glibc's default allocator, then kept, and the
    resident memory before and after the kept memory is released."""
    default = faults_per_step()
    applied = keep_freed_memory()
    kept = faults_per_step()
    held = rss_mib()
    released = release_freed_memory()
    r = {"default": default, "applied": applied, "kept": kept, "released": released}
    print(json.dumps(r | {"rss_held": held, "rss_released": rss_mib()}))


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
    # what the heap kept (at least the 2 x 56 MiB of a step's largest pair) goes back
    assert r["released"] and r["rss_held"] - r["rss_released"] > 100


@pytest.mark.slow
def test_peak_memory_is_the_runs_own_not_its_parents():
    from bevlab.jobs import peak_memory

    held = torch.ones(512 * 2**18)  # this process holds 512 MiB, touched
    code = "from bevlab.jobs import peak_memory; print(peak_memory()['peak_rss_mib'])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert float(out.stdout) < peak_memory()["peak_rss_mib"] - 400
    del held


def test_allocator_setting_does_not_change_the_run():
    on = compose_train(["profile=smoke"])
    off = compose_train(["profile=smoke", "trainer.keep_freed_memory=false"])
    assert on.trainer.keep_freed_memory is True
    assert config_hash(on) == config_hash(off)
