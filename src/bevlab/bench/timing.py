"""Timing and memory helpers of the benchmarks: the median of repeated runs after warm-up,
the machine's load, the resident set and its peak rise while a function runs."""

from __future__ import annotations

import os
import resource
import statistics
import sys
import time

from bevlab.allocator import release_freed_memory


def timed(fn, repeats: int = 7, warmup: int = 2, sync=lambda: None) -> float:
    """Median wall time (s) of ``fn()``."""
    for _ in range(warmup):
        fn()
    sync()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        sync()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def machine_load() -> dict:
    load = os.getloadavg()[0]
    busy = load > 0.25 * (os.cpu_count() or 1)
    if busy:
        print(
            f"bench: the machine is busy (1-minute load {load:.1f} on {os.cpu_count()} cores): "
            "its figures are not comparable; rerun on an idle machine",
            file=sys.stderr,
        )
    return {"machine/load_1min": load, "machine/busy": busy}


def rss_mib() -> float:
    """Current resident set size of this process (MiB), from /proc (Linux)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def peak_rss_rise(fn, interval: float = 0.001) -> float:
    """The highest rise (MiB) of the resident set over its value before ``fn()``, polled
    every ``interval`` seconds by a thread while ``fn`` runs (torch ops release the GIL).
    The memory the allocator keeps (``bevlab.allocator``) is given back first, so that
    ``fn`` maps what it needs anew."""
    import gc
    import threading

    gc.collect()
    release_freed_memory()
    base, peak, done = rss_mib(), [0.0], threading.Event()

    def poll():
        while not done.is_set():
            peak[0] = max(peak[0], rss_mib() - base)
            time.sleep(interval)

    t = threading.Thread(target=poll, daemon=True)
    t.start()
    try:
        fn()
    finally:
        done.set()
        t.join()
    return max(peak[0], rss_mib() - base)
