"""Timing small computations on a shared machine (book: chapter 7, its section on the measured
complexity of the networks): every candidate runs in interleaved rounds and the fastest round counts,
the least disturbed estimate."""

from __future__ import annotations

import time
from collections.abc import Callable


def time_interleaved(
    candidates: dict[str, Callable[[], object]],
    steps: int,
    rounds: int,
    warmup: int = 5,
    clock: Callable[[], float] = time.perf_counter,
) -> dict[str, float]:
    """Microseconds per call of each candidate: fastest of ``rounds`` interleaved rounds of ``steps``.

    ``clock`` is wall time by default; ``time.process_time`` (CPU time of this process) is steadier
    on a loaded machine.
    """
    for fn in candidates.values():
        for _ in range(warmup):
            fn()
    best = {name: float("inf") for name in candidates}
    for _ in range(rounds):
        for name, fn in candidates.items():
            start = clock()
            for _ in range(steps):
                fn()
            best[name] = min(best[name], (clock() - start) / steps * 1e6)
    return best
