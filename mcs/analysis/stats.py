"""The statistics of the book's results chapters, in one place.

Every comparison of the book is over training seeds: a method trained with seed ``s`` is evaluated on
test episodes that are the same for every method, so a value of method A and a value of method B
with the same seed form a pair. This module holds

- the interval of one mean over seeds (:func:`mean_ci95`), and the Welch interval of a linear
  contrast of independent groups (:func:`contrast_ci95`), the unpaired interval that the exercises of
  chapters 9 to 11 set against the paired one;
- the paired comparison of two methods over the same seeds (:func:`paired_contrast`, the paired
  t-test) and the Holm-Bonferroni correction for a family of such tests (:func:`holm`), with which
  chapters 9, 10 and 11 compare methods;
- aggregates over runs and scenario points in the style of Agarwal et al. (2021), "Deep
  reinforcement learning at the edge of the statistical precipice" (the ``rliable`` library): the
  interquartile mean (:func:`iqm`), the stratified bootstrap interval
  (:func:`stratified_bootstrap_ci`), the probability of improvement
  (:func:`probability_of_improvement`, :func:`probability_of_improvement_ci`), used by chapter 10
  over the points of its sweeps.

A score array of the aggregates has shape ``(runs, tasks)``: one row per run (training seed), one
column per task (scenario point). Every function raises ``ValueError`` naming the argument and its
bad value. Nothing here reads result files: :mod:`mcs.reports.plotting` and :mod:`mcs.reports.report` do.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy import stats

from mcs.core.validation import check_int

# --------------------------------------------------------------------------- checks of the inputs


def _check_level(level: float) -> float:
    """``level`` as a float strictly between 0 and 1 (``ValueError`` otherwise)."""
    level = float(level)
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie strictly between 0 and 1, got {level}")
    return level


def _finite(name: str, values) -> np.ndarray:
    """``values`` as a float array with finite entries only (``ValueError`` naming ``name`` otherwise)."""
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be numbers, got {values!r}") from error
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {array.tolist()}")
    return array


def _scores(name: str, scores, min_runs: int = 1) -> np.ndarray:
    """``scores`` as a finite float array of shape ``(runs, tasks)`` with at least ``min_runs`` runs."""
    array = _finite(name, scores)
    if array.ndim != 2 or array.shape[1] < 1:
        raise ValueError(
            f"{name} must have shape (runs, tasks) with at least one task, got shape {array.shape}"
        )
    if array.shape[0] < min_runs:
        raise ValueError(f"{name} needs at least {min_runs} runs (rows), got shape {array.shape}")
    return array


def _check_reps(reps: int) -> int:
    """``reps`` as a positive int (``ValueError`` otherwise)."""
    return check_int("reps", reps, 1)


# --------------------------------------------------------------------------- one mean, one contrast


def mean_ci95(samples: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Mean and half-width of the 95% t-interval along ``axis`` (half-width 0 for one sample).

    For values ``x_1, ..., x_n`` (one per seed): the mean ``xbar`` and the half-width
    ``t_{0.975, n-1} * s / sqrt(n)``, ``s`` the sample standard deviation (``ddof=1``). Chapter 9
    ("Statistics over seeds") defines it; every interval of the figures and tables of chapters 9
    and 10 is one.
    """
    samples = np.asarray(samples, dtype=float)
    n = samples.shape[axis]
    if n < 1:
        raise ValueError(
            f"mean_ci95 needs at least one sample along axis {axis} of samples, got shape {samples.shape}"
        )
    mean = samples.mean(axis=axis)
    if n == 1:
        return mean, np.zeros_like(mean)
    half = stats.t.ppf(0.975, n - 1) * samples.std(axis=axis, ddof=1) / np.sqrt(n)
    return mean, half


def contrast_ci95(groups: list, weights: list[float]) -> dict:
    """A linear contrast ``sum_i w_i mean_i`` of independent groups with its 95% Welch interval.

    The standard error is ``sqrt(sum_i w_i^2 s_i^2 / n_i)`` and the degrees of freedom the
    Welch-Satterthwaite value ``SE^4 / sum_i (w_i^2 s_i^2 / n_i)^2 / (n_i - 1)``. Every group needs at
    least two samples (``ValueError`` otherwise). Returns ``{"estimate", "ci95", "df", "n"}``; when every
    group has zero spread the half-width is 0 and ``df`` is ``inf``. The book's exercises set it against
    the paired interval: for two methods evaluated on the same seeds, :func:`paired_contrast` is the
    paired counterpart, with which the chapters compare methods.
    """
    if len(groups) != len(weights) or not groups:
        raise ValueError(
            f"groups and weights: contrast_ci95 needs one weight per group, "
            f"got {len(groups)} groups, {len(weights)} weights"
        )
    samples = [np.asarray(g, dtype=float).ravel() for g in groups]
    counts = [s.size for s in samples]
    if min(counts) < 2:
        raise ValueError(f"groups: contrast_ci95 needs at least 2 samples per group, got sizes {counts}")
    terms = np.asarray([w * w * s.var(ddof=1) / s.size for w, s in zip(weights, samples, strict=True)])
    estimate = float(sum(w * s.mean() for w, s in zip(weights, samples, strict=True)))
    se2 = float(terms.sum())
    if se2 == 0.0:
        return {"estimate": estimate, "ci95": 0.0, "df": float("inf"), "n": counts}
    df = se2**2 / float(np.sum(terms**2 / (np.asarray(counts) - 1)))
    return {
        "estimate": estimate,
        "ci95": float(stats.t.ppf(0.975, df) * np.sqrt(se2)),
        "df": float(df),
        "n": counts,
    }


# --------------------------------------------------------------------------- paired comparisons


@dataclass(frozen=True)
class PairedContrast:
    """The paired comparison of two methods over the same seeds (see :func:`paired_contrast`)."""

    mean: float  # mean of the differences d_s = a_s - b_s
    half_width: float  # half-width of the t-interval of the mean difference at ``level``
    low: float  # mean - half_width
    high: float  # mean + half_width
    n: int  # number of pairs (seeds)
    df: int  # degrees of freedom, n - 1
    p_value: float  # two-sided p-value of the paired t-test of "mean difference = 0"
    wins: int  # number of pairs with a_s > b_s
    level: float  # confidence level of the interval


def paired_contrast(a, b, level: float = 0.95) -> PairedContrast:
    """The mean difference ``a - b`` over paired seeds, its t-interval and the paired t-test.

    ``a`` and ``b`` hold one value per seed, in the same seed order (``n >= 2`` pairs). With the
    differences ``d_s = a_s - b_s``, their mean ``dbar`` and sample standard deviation ``s_d``:
    the interval is ``dbar +- t_{(1+level)/2, n-1} * s_d / sqrt(n)`` and the p-value that of
    ``t = dbar / (s_d / sqrt(n))`` on ``n - 1`` degrees of freedom, two-sided
    (``scipy.stats.ttest_rel``). When every difference is the same the half-width is 0 and the
    p-value is 1 if that difference is 0, else 0. Because the seed's share of the variation cancels
    in ``d_s``, the interval is much narrower than Welch's (:func:`contrast_ci95`) when the two
    methods' values move together over seeds. The results chapters (9, 10 and 11) compare methods
    with it.
    """
    level = _check_level(level)
    a, b = _finite("a", a), _finite("b", b)
    if a.ndim != 1 or b.ndim != 1 or a.shape != b.shape:
        raise ValueError(
            f"a and b must be 1-D with the same length (one value per seed), "
            f"got shapes {a.shape} and {b.shape}"
        )
    n = a.size
    if n < 2:
        raise ValueError(f"a and b need at least 2 pairs, got n = {n}")
    d = a - b
    mean, wins = float(d.mean()), int(np.sum(a > b))
    if np.ptp(d) == 0.0:  # no spread: ttest_rel returns nan or inf with a precision warning
        p = 1.0 if mean == 0.0 else 0.0
        return PairedContrast(mean, 0.0, mean, mean, n, n - 1, p, wins, level)
    test = stats.ttest_rel(a, b)
    interval = test.confidence_interval(level)
    low, high = float(interval.low), float(interval.high)
    return PairedContrast(mean, (high - low) / 2.0, low, high, n, n - 1, float(test.pvalue), wins, level)


class HolmResult(NamedTuple):
    """Adjusted p-values and reject flags of :func:`holm`, in the input order."""

    adjusted: np.ndarray  # float, in [0, 1]
    reject: np.ndarray  # bool, adjusted <= alpha


def holm(p_values, alpha: float = 0.05) -> HolmResult:
    """The Holm-Bonferroni step-down correction of ``m`` p-values at family-wise level ``alpha``.

    Sort the p-values, ``p_(1) <= ... <= p_(m)``; the adjusted value of the ``i``-th smallest is
    ``max_{j <= i} min(1, (m - j + 1) p_(j))`` (monotone in the sorted order, capped at 1), and a
    hypothesis is rejected when its adjusted value is ``<= alpha``, which is the step-down rule
    "reject ``p_(1)``, ``p_(2)``, ... while ``p_(i) <= alpha / (m - i + 1)``". It keeps the
    probability of any false rejection in the family at most ``alpha``. Returns both arrays in the
    input order. The results chapters (9, 10 and 11) correct their families of paired tests with it.
    (SciPy has no Holm correction: ``scipy.stats.false_discovery_control`` controls the false
    discovery rate.)
    """
    alpha = float(alpha)
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must lie strictly between 0 and 1, got {alpha}")
    p = _finite("p_values", p_values)
    if p.ndim != 1 or p.size < 1:
        raise ValueError(f"p_values must be a non-empty 1-D sequence, got shape {p.shape}")
    if np.any((p < 0.0) | (p > 1.0)):
        raise ValueError(f"p_values must lie in [0, 1], got {p.tolist()}")
    m = p.size
    order = np.argsort(p, kind="stable")
    stepped = np.minimum(1.0, (m - np.arange(m)) * p[order])
    adjusted = np.empty(m)
    adjusted[order] = np.maximum.accumulate(stepped)
    return HolmResult(adjusted, adjusted <= alpha)


# --------------------------------------------------------------------------- aggregates over runs and tasks


def iqm(scores) -> float:
    """The interquartile mean: the mean of the middle 50% of all ``runs x tasks`` values.

    ``scipy.stats.trim_mean(x, 0.25)`` over the flattened scores: the lowest and the highest
    ``floor(N / 4)`` of the ``N`` values are cut, the rest averaged. Robust to an outlying run, yet
    uses half the values (Agarwal et al. 2021). Chapter 10 aggregates methods over its points with it.
    """
    values = _finite("scores", scores).ravel()
    if values.size < 1:
        raise ValueError(f"scores must hold at least one value, got shape {np.shape(scores)}")
    return float(stats.trim_mean(values, 0.25))


@dataclass(frozen=True)
class BootstrapInterval:
    """A point estimate with its percentile bootstrap interval (see :func:`stratified_bootstrap_ci`)."""

    estimate: float  # the statistic of the data themselves
    low: float  # the (1 - level) / 2 percentile of the bootstrap distribution
    high: float  # the (1 + level) / 2 percentile
    level: float
    reps: int


def _stratified_bootstrap(
    columns: list[np.ndarray], statistic: Callable, estimate: float, reps: int, level: float, seed: int
) -> BootstrapInterval:
    """Percentile interval of ``statistic(*columns)``, each column resampled on its own
    (``scipy.stats.bootstrap`` with independent samples), from ``numpy.random.default_rng(seed)``."""
    result = stats.bootstrap(
        columns,
        statistic,
        n_resamples=reps,
        vectorized=False,
        paired=False,
        confidence_level=level,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    interval = result.confidence_interval
    return BootstrapInterval(float(estimate), float(interval.low), float(interval.high), level, reps)


def stratified_bootstrap_ci(
    scores, statistic: Callable[[np.ndarray], float], reps: int = 2000, level: float = 0.95, seed: int = 0
) -> BootstrapInterval:
    """The statistic of a ``(runs, tasks)`` score array with its stratified percentile bootstrap interval.

    One bootstrap replicate draws, for each task independently, ``runs`` runs with replacement from
    that task's column (stratified by task, as in Agarwal et al. 2021), and applies ``statistic`` to
    the resampled ``(runs, tasks)`` array; the interval is the ``(1 - level) / 2`` and
    ``(1 + level) / 2`` percentiles of ``reps`` replicates. The estimate is ``statistic(scores)``.
    Needs at least 2 runs; deterministic given ``seed``. Chapter 10 puts intervals on the IQM
    (:func:`iqm`) of each method with it.
    """
    scores = _scores("scores", scores, min_runs=2)
    level, reps = _check_level(level), _check_reps(reps)
    if not callable(statistic):
        raise ValueError(f"statistic must be callable, got {statistic!r}")

    def on_columns(*columns):
        return statistic(np.stack(columns, axis=-1))

    return _stratified_bootstrap(list(scores.T), on_columns, statistic(scores), reps, level, seed)


def _improvement(x: np.ndarray, y: np.ndarray) -> float:
    """``mean_t P(X_t > Y_t) + 0.5 P(X_t = Y_t)`` over all run pairs of each task ``t``."""
    wins = x[:, None, :] > y[None, :, :]
    ties = x[:, None, :] == y[None, :, :]
    return float(np.mean(wins.mean(axis=(0, 1)) + 0.5 * ties.mean(axis=(0, 1))))


def _pair_of_scores(x, y, min_runs: int) -> tuple[np.ndarray, np.ndarray]:
    """``x`` and ``y`` as ``(runs, tasks)`` arrays with the same number of tasks."""
    x, y = _scores("x", x, min_runs), _scores("y", y, min_runs)
    if x.shape[1] != y.shape[1]:
        raise ValueError(
            f"x and y must have the same number of tasks (columns), got shapes {x.shape} and {y.shape}"
        )
    return x, y


def probability_of_improvement(x, y) -> float:
    """The probability that a run of method X beats a run of method Y, averaged over the tasks.

    For task ``t`` with runs ``x_1..x_n`` and ``y_1..y_m``: ``P_t = (1 / (n m)) sum_i sum_j
    [x_i > y_j] + 0.5 [x_i = y_j]``, the Mann-Whitney ``U`` statistic of X divided by ``n m``; the
    result is ``mean_t P_t`` (Agarwal et al. 2021). It is 0.5 when the two are exchangeable and 1
    when every run of X beats every run of Y. ``x`` and ``y`` have shapes ``(n, tasks)`` and
    ``(m, tasks)``. Chapter 10 uses it.
    """
    x, y = _pair_of_scores(x, y, min_runs=1)
    return _improvement(x, y)


def probability_of_improvement_ci(
    x, y, reps: int = 2000, level: float = 0.95, seed: int = 0
) -> BootstrapInterval:
    """:func:`probability_of_improvement` with its stratified percentile bootstrap interval.

    One replicate resamples, within each task, the runs of ``x`` and the runs of ``y`` with
    replacement and independently of each other, then computes the probability of improvement; the
    interval is the percentile interval of ``reps`` replicates, as in
    :func:`stratified_bootstrap_ci`. Needs at least 2 runs of each; deterministic given ``seed``.
    Chapter 10 uses it.
    """
    x, y = _pair_of_scores(x, y, min_runs=2)
    level, reps = _check_level(level), _check_reps(reps)
    tasks = x.shape[1]

    def on_columns(*columns):
        return _improvement(np.stack(columns[:tasks], axis=-1), np.stack(columns[tasks:], axis=-1))

    return _stratified_bootstrap(list(x.T) + list(y.T), on_columns, _improvement(x, y), reps, level, seed)
