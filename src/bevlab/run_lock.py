"""One process per run directory.

Two identical commands started at once share one stable run directory: both would write
its ``train.log``, logs and checkpoints. ``hold_run_dir`` takes an exclusive ``flock`` on
``<run_dir>/.lock`` (the file holds the owner's pid and host); a second process fails at
once with ``RunDirLocked`` naming the holder. The kernel releases the lock when its holder
exits, however it exits, so a killed run never leaves a stale lock. A stage shared by
several recipes waits for the lock instead, then reuses what the holder trained. Only the
rank-0 process of a multi-process (DDP) launch takes it: the other ranks run the same
command.
"""

from __future__ import annotations

import contextlib
import fcntl
import logging
import os
import socket
from collections.abc import Iterator
from pathlib import Path

log = logging.getLogger(__name__)


class RunDirLocked(RuntimeError):
    pass


def is_secondary_rank() -> bool:
    return any(int(os.environ.get(k, "0") or 0) > 0 for k in ("RANK", "LOCAL_RANK", "NODE_RANK"))


@contextlib.contextmanager
def hold_run_dir(run_dir: Path, wait: bool = False) -> Iterator[None]:
    """Hold ``run_dir``'s lock for the ``with`` block; ``RunDirLocked`` if another
    process holds it, or with ``wait`` (a stage that several recipes share: the second
    one reuses what the first trains) wait for it, saying for whom."""
    if is_secondary_rank():
        yield
        return
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / ".lock"
    f = open(path, "a+")
    try:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "another process"
            if not wait:
                raise RunDirLocked(
                    f"{run_dir}: already in use by {holder} (the same command is running); "
                    f"wait for it to finish, or stop it and rerun to resume"
                ) from None
            log.warning("%s: in use by %s; waiting for it to finish", run_dir, holder)
            fcntl.flock(f, fcntl.LOCK_EX)
        f.seek(0)
        f.truncate()
        f.write(f"pid {os.getpid()} on {socket.gethostname()}\n")
        f.flush()
        yield
    finally:
        f.close()  # releases the lock
