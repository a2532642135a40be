"""Large CPU tensors without page faults: keep freed memory in the heap for reuse.

glibc's malloc gives every allocation above its mmap threshold (32 MiB at most) fresh
pages from the OS and unmaps them when the block is freed, so each new tensor of that
size pays a page fault per 4 KiB page and the kernel's zeroing of it. A RendBEV step
allocates and frees tens of such tensors every step (the rendered pixels, the loss'
intermediates and their gradients: C x M floats, 37 MB for 8 x 8 targets of 192 x 108
px), and the faults grow with the work: render+loss at 8 target frames cost 1.5-1.8x per
frame what it cost at one (``make bench``, scaling). ``keep_freed_memory`` turns mmap
allocation off and raises the trim threshold (``mallopt``: M_MMAP_MAX = 0,
M_TRIM_THRESHOLD = 1 GiB): freed blocks go back to the heap and the next step reuses
them, already mapped. The process keeps up to that much freed memory resident.
PyTorch's CPU tuning guide recommends jemalloc or tcmalloc for the same reason; this
needs no preloaded library. It changes speed only, never results.
"""

from __future__ import annotations

import ctypes
import ctypes.util

M_TRIM_THRESHOLD, M_MMAP_MAX = -1, -4  # glibc's malloc.h
KEPT = {M_TRIM_THRESHOLD: 1 << 30, M_MMAP_MAX: 0}


def _glibc() -> ctypes.CDLL | None:
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c"))
        libc.gnu_get_libc_version  # noqa: B018 (only glibc has it)
    except (OSError, AttributeError, TypeError):
        return None
    return libc


def keep_freed_memory() -> bool:
    """Keep freed memory for reuse, in this process and the worker processes it forks
    later. False where the C library is not glibc (the allocator is then left as it is)."""
    libc = _glibc()
    return libc is not None and all(libc.mallopt(p, v) == 1 for p, v in KEPT.items())


def release_freed_memory() -> bool:
    """Give the freed memory the heap holds back to the OS now (``malloc_trim``), e.g.
    before measuring what a computation maps. False where the C library is not glibc."""
    libc = _glibc()
    return libc is not None and libc.malloc_trim(0) in (0, 1)
