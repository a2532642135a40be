"""What a run writes besides its checkpoint: JSON outputs (rank 0 alone, atomically), the
process' memory high-water marks and the record of where it ran (``environment``: the
code's git commit, package versions, hardware), which ``metrics.json`` carries."""

from __future__ import annotations

import functools
import json
import os
import platform
import resource
import subprocess
from importlib import metadata
from pathlib import Path

import torch
from lightning.pytorch.utilities import rank_zero_only

from bevlab.formats.files import atomic_write_bytes

PACKAGES = (
    "bevlab",
    "torch",
    "lightning",
    "hydra-core",
    "omegaconf",
    "torchmetrics",
    "kornia",
    "timm",
    "optuna",
    "numpy",
)


@rank_zero_only
def write_json(path: Path, data: dict) -> None:
    """A run's JSON output (rank 0 alone: the other ranks of a DDP launch hold the same)."""
    atomic_write_bytes(path, json.dumps(data, indent=1, sort_keys=True).encode())


def peak_memory() -> dict[str, float]:
    """High-water marks of this process: resident memory (MiB) and, on CUDA, the memory
    allocated by torch (MiB). The resident peak is Linux's VmHWM: ``getrusage``'s
    ``ru_maxrss`` also counts the parent's memory at the fork that started this process
    (a run started by a large process, e.g. a sweep or the benchmarks, read as large)."""
    try:
        with open("/proc/self/status") as f:
            hwm = next(int(line.split()[1]) for line in f if line.startswith("VmHWM:"))
    except (OSError, StopIteration):  # not Linux
        hwm = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    out = {"peak_rss_mib": round(hwm / 1024, 1)}  # both in KiB
    if torch.cuda.is_available():
        out["peak_gpu_mib"] = round(torch.cuda.max_memory_allocated() / 2**20, 1)
    return out


def git_commit(path: Path = Path(__file__)) -> str | None:
    """The commit of the git checkout holding ``path`` (``+dirty`` with uncommitted changes
    to tracked files), or None for an installed copy outside a checkout."""
    cwd = Path(path).resolve().parent

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()

    try:
        commit = git("rev-parse", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("+dirty" if dirty else "")


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), or what ``platform`` knows."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


@functools.cache
def environment() -> dict:
    """Where this process runs: the bevlab code's git commit, the versions of the packages
    that decide results, Python, the platform and the hardware (CPU, cores, GPUs)."""
    versions: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    gpus = (
        [torch.cuda.get_device_name(i) for i in range(torch.cuda.device_count())]
        if torch.cuda.is_available()
        else []
    )
    return {
        "git_commit": git_commit(),
        "packages": versions,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "hardware": {
            "cpu": cpu_model(),
            "cpu_cores": os.cpu_count(),
            "machine": platform.machine(),
            "gpus": gpus,
            "cuda": torch.version.cuda if gpus else None,
        },
    }
