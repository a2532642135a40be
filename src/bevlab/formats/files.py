"""Atomic file writes (temporary file beside the target, fsync, rename) with the umask's
mode, and the one-line error of a full disk. Standard library only: a process that only
writes results imports nothing heavy."""

from __future__ import annotations

import errno
import os
import shutil
import tempfile
from pathlib import Path


class DiskFullError(OSError):
    """No space left for a file: one line naming its folder, the space it needs and the
    space free there."""

    def __init__(self, path: Path, needed_bytes: int):
        path = Path(path)
        try:
            free = f"{shutil.disk_usage(path.parent).free / 2**20:.1f} MiB free"
        except OSError:
            free = "free space unknown"
        super().__init__(
            errno.ENOSPC,
            f"{path.parent}: no space left on the device for {path.name} (needs about "
            f"{needed_bytes / 2**20:.1f} MiB, {free}); free space there or point "
            f"paths.output_dir elsewhere, then rerun the same command",
        )

    def __str__(self) -> str:
        return self.strerror


def process_umask() -> int:
    """This process' umask, read without changing it (Linux' /proc; else set and reset)."""
    try:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1], 8) for line in f if line.startswith("Umask:"))
    except (OSError, StopIteration):
        mask = os.umask(0o022)
        os.umask(mask)
        return mask


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write to a temporary file beside ``path`` and rename: readers see all or nothing.
    The file gets the mode of any file this process creates (0666 less the umask;
    ``mkstemp``'s own 0600 would hide it from a cluster's other users). A failed write
    leaves nothing behind; a full disk is a ``DiskFullError``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~process_umask())
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(e, OSError) and e.errno == errno.ENOSPC:
            raise DiskFullError(path, len(data)) from None
        raise
