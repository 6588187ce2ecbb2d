"""Keep freed memory in the process: :func:`keep_freed_memory` (the trainer calls it).

An update allocates and frees tensors of a few MB hundreds of times per iteration. glibc's
``malloc`` serves blocks above its mmap threshold (128 KiB at first) with fresh pages from the
kernel and gives them back on ``free``, so every such tensor first pays a page fault for each of
its 4 KiB pages, with the kernel zeroing each one: on the CKAN users' actor this took about a third
of the update's time (``book/results/bench_speed.txt``). Raising the mmap threshold and the trim
threshold to 1 GiB lets freed blocks stay on the heap and be reused, at the price of a process that
keeps its peak heap (a few hundred MB for the trainer) until it ends. Numbers are unchanged: only
where memory comes from changes.

Only glibc has ``mallopt``; elsewhere (macOS, musl) :func:`keep_freed_memory` does nothing and
returns False.
"""

from __future__ import annotations

import ctypes
import ctypes.util

# mallopt's parameter numbers (glibc's malloc.h)
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
KEEP_BYTES = 1 << 30

_kept = False


def keep_freed_memory() -> bool:
    """Ask glibc to serve blocks below 1 GiB from its heap and to keep up to 1 GiB freed at the top of
    it (see the module docstring). Idempotent; returns whether the allocator took both settings."""
    global _kept
    if _kept:
        return True
    name = ctypes.util.find_library("c")
    try:
        mallopt = ctypes.CDLL(name).mallopt
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    _kept = bool(mallopt(M_MMAP_THRESHOLD, KEEP_BYTES)) and bool(mallopt(M_TRIM_THRESHOLD, KEEP_BYTES))
    return _kept
