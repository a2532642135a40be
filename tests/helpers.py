"""Helpers shared by tests that run bevlab in subprocesses."""

import signal


def default_sigint() -> None:
    """``preexec_fn`` for subprocesses that a test interrupts: a background shell (e.g. CI)
    starts its jobs with SIGINT ignored, and Python then installs no KeyboardInterrupt
    handler."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
