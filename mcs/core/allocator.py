"""Keep freed memory in the process: :func:`~mcs.core.allocator.keep_freed_memory` (the trainer calls it).

An update allocates and frees tensors of a few MB many times per iteration. glibc's
``malloc`` serves large blocks with fresh pages from the kernel and gives them back when they are
freed (``munmap``, or by trimming the top of its heap), so such a tensor pays a page fault for each of
its 4 KiB pages, with the kernel zeroing each one, every time. Raising the mmap threshold and the trim
threshold to 1 GiB keeps freed blocks on the heap for the next tensor, at the price of a process that
keeps its largest heap until it ends. One forward and backward pass of the CKAN users' actor at the
update's batch took 0.082 s without this setting and 0.035 s with it (``book/results/bench_speed.txt``,
its levers; book: Reproducing the book, "The trainer before and after its speed work"). The numbers
computed are unchanged: only where their memory comes from changes.

Only glibc has ``mallopt``; elsewhere (macOS, musl) :func:`~mcs.core.allocator.keep_freed_memory` does
nothing and returns False.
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
