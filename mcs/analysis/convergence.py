"""The convergence check of a training curve (book: chapter 9, "A small training run, live",
eq. eq-ch9-conv): the relative change of the windowed mean over the last part of training."""

from __future__ import annotations

import numpy as np

CONVERGENCE_WINDOW = 200  # episodes per averaging window
CONVERGENCE_TAIL = 0.2  # the last 20% of training
CONVERGENCE_TOLERANCE = 0.02  # relative change allowed over the tail


def convergence_change(curve, window: int = CONVERGENCE_WINDOW, tail: float = CONVERGENCE_TAIL) -> float:
    """Relative change of the windowed mean over the last ``tail`` of training.

    ``(mean(curve[n - w:]) - mean(curve[m - w:m])) / mean(curve[m - w:m])`` with ``m = (1 - tail) n``
    and ``w = window``: the average of the last ``w`` episodes against the average of the ``w``
    episodes before the tail began.
    """
    curve = np.asarray(curve, dtype=np.float64)
    n = curve.size
    start = int(round((1.0 - tail) * n))
    if start < window:
        raise ValueError(
            f"a curve of {n} episodes is too short for windows of {window} before its last {tail:.0%}"
        )
    before = curve[start - window : start].mean()
    return float((curve[n - window :].mean() - before) / abs(before))
