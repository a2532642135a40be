"""The entry points' way with bad input: one line naming the file or config key, exit 2.

bevlab's checks raise ValueError (a config value, a data file), FileNotFoundError, a
full disk (``DiskFullError``) or a run directory in use (``RunDirLocked``), each with a
message that names what is wrong and what was expected; a traceback adds nothing for the
user. ``HYDRA_FULL_ERROR=1`` shows it anyway (as Hydra does for its own errors).
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable

from bevlab.data.encodings import DiskFullError
from bevlab.run_lock import RunDirLocked

USER_ERRORS = (ValueError, FileNotFoundError, DiskFullError, RunDirLocked)


def user_errors_in_one_line(prog: str) -> Callable:
    """Decorate an entry point: a ``USER_ERRORS`` exception prints ``<prog>: <message>``
    on stderr and exits with status 2."""

    def wrap(fn: Callable) -> Callable:
        @functools.wraps(fn)
        def run(*args, **kwargs):
            try:
                return fn(*args, **kwargs)
            except USER_ERRORS as e:
                if os.environ.get("HYDRA_FULL_ERROR") == "1":
                    raise
                print(f"{prog}: {e}", file=sys.stderr, flush=True)
                raise SystemExit(2) from None

        return run

    return wrap
