"""Unit tests of ``mcs.analysis.stats``: each statistic against SciPy, a value worked by hand or a brute-force
reference, plus the properties that define it and the errors on bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from mcs.analysis.stats import (
    BootstrapInterval,
    PairedContrast,
    contrast_ci95,
    holm,
    iqm,
    mean_ci95,
    paired_contrast,
    probability_of_improvement,
    probability_of_improvement_ci,
    stratified_bootstrap_ci,
)
from mcs.reports import comparisons, plotting, report

# --------------------------------------------------------------------------- the moved functions


def test_plotting_and_report_use_the_functions_of_mcs_stats():
    assert plotting.mean_ci95 is mean_ci95 and report.mean_ci95 is mean_ci95
    assert comparisons.paired_contrast is paired_contrast and comparisons.holm is holm


def test_mean_ci95_along_an_axis_and_on_bad_input():
    x = np.array([[1.0, 10.0], [2.0, 10.0], [4.0, 13.0], [7.0, 11.0]])
    mean, half = mean_ci95(x)
    assert mean.tolist() == pytest.approx([3.5, 11.0])
    assert half.tolist() == pytest.approx((stats.t.ppf(0.975, 3) * x.std(axis=0, ddof=1) / 2.0).tolist())
    mean1, half1 = mean_ci95(x.T, axis=1)
    assert mean1.tolist() == pytest.approx(mean.tolist()) and half1.tolist() == pytest.approx(half.tolist())
    with pytest.raises(ValueError, match=r"samples, got shape \(0,\)"):
        mean_ci95(np.array([]))


def test_contrast_ci95_errors_name_the_argument():
    with pytest.raises(ValueError, match="groups: .*at least 2 samples per group, got sizes \\[1, 2\\]"):
        contrast_ci95([[1.0], [2.0, 3.0]], [1.0, -1.0])
    with pytest.raises(ValueError, match="groups and weights: .*got 1 groups, 2 weights"):
        contrast_ci95([[1.0, 2.0]], [1.0, -1.0])


# --------------------------------------------------------------------------- paired contrast


def test_paired_contrast_matches_scipy_ttest_rel():
    rng = np.random.default_rng(3)
    seed_effect = rng.normal(0.0, 10.0, size=6)  # shared by both methods: cancels in the differences
    a = seed_effect + 1.0 + rng.normal(0.0, 0.5, size=6)
    b = seed_effect + rng.normal(0.0, 0.5, size=6)
    for level in (0.95, 0.9):
        out = paired_contrast(a, b, level=level)
        ref = stats.ttest_rel(a, b)
        ci = ref.confidence_interval(level)
        assert isinstance(out, PairedContrast) and out.level == level
        assert out.mean == pytest.approx(float(np.mean(a - b)))
        assert (out.low, out.high) == (pytest.approx(float(ci.low)), pytest.approx(float(ci.high)))
        assert out.half_width == pytest.approx((float(ci.high) - float(ci.low)) / 2)
        assert out.low == pytest.approx(out.mean - out.half_width)
        assert out.p_value == pytest.approx(float(ref.pvalue))
        assert (out.n, out.df, out.wins) == (6, 5, int(np.sum(a > b)))
    # the half-width by hand: t_{0.975, 5} s_d / sqrt(6)
    d = a - b
    assert paired_contrast(a, b).half_width == pytest.approx(
        stats.t.ppf(0.975, 5) * d.std(ddof=1) / np.sqrt(6)
    )
    # pairing removes the seed effect: the paired interval is much narrower than Welch's
    welch = contrast_ci95([a, b], [1.0, -1.0])
    assert paired_contrast(a, b).half_width < welch["ci95"] / 5
    assert paired_contrast(a, b).low > 0 > welch["estimate"] - welch["ci95"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        out.mean = 0.0


def test_paired_contrast_by_hand_and_without_spread():
    out = paired_contrast([3.0, 5.0, 4.0], [1.0, 2.0, 4.0])  # d = 2, 3, 0: mean 5/3, s_d^2 = 7/3
    assert out.mean == pytest.approx(5 / 3)
    assert out.half_width == pytest.approx(stats.t.ppf(0.975, 2) * np.sqrt(7 / 3 / 3))
    assert out.wins == 2  # the tie (4, 4) is not a win
    same = paired_contrast([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert (same.mean, same.half_width, same.p_value, same.wins) == (0.0, 0.0, 1.0, 0)
    shifted = paired_contrast([2.0, 3.0, 4.0], [1.0, 2.0, 3.0])
    assert (shifted.mean, shifted.low, shifted.high, shifted.p_value, shifted.wins) == (1.0, 1.0, 1.0, 0.0, 3)


def test_paired_contrast_rejects_bad_input():
    with pytest.raises(ValueError, match=r"a and b must be 1-D with the same length.*\(3,\) and \(2,\)"):
        paired_contrast([1.0, 2.0, 3.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="at least 2 pairs, got n = 1"):
        paired_contrast([1.0], [2.0])
    with pytest.raises(ValueError, match="level must lie strictly between 0 and 1, got 95.0"):
        paired_contrast([1.0, 2.0], [2.0, 2.0], level=95)
    with pytest.raises(ValueError, match="b must be finite"):
        paired_contrast([1.0, 2.0], [2.0, np.nan])


# --------------------------------------------------------------------------- Holm-Bonferroni


def test_holm_textbook_example():
    # sorted: 0.005 * 4 = 0.02, 0.01 * 3 = 0.03, 0.03 * 2 = 0.06, 0.04 * 1 = 0.04 -> max(0.06, 0.04)
    adjusted, reject = holm([0.01, 0.04, 0.03, 0.005])
    assert adjusted.tolist() == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert reject.tolist() == [True, False, False, True]
    # capped at 1, and a stricter alpha rejects less
    assert holm([0.6, 0.7]).adjusted.tolist() == [1.0, 1.0]  # 0.6 * 2 = 1.2 -> 1, then max(1, 0.7)
    assert holm([0.01, 0.04, 0.03, 0.005], alpha=0.025).reject.tolist() == [False, False, False, True]
    assert holm([0.2]).adjusted.tolist() == [0.2]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=12), st.floats(0.001, 0.5))
def test_holm_properties(p, alpha):
    adjusted, reject = holm(p, alpha=alpha)
    p = np.asarray(p)
    m = p.size
    assert adjusted.shape == (m,) and reject.dtype == bool
    assert np.all(adjusted >= p) and np.all(adjusted <= 1.0)
    assert np.all(adjusted <= np.minimum(1.0, m * p) + 1e-12)  # never above Bonferroni
    order = np.argsort(p, kind="stable")
    assert np.all(np.diff(adjusted[order]) >= 0)
    assert reject.tolist() == (adjusted <= alpha).tolist()
    # the step-down rule: reject the i-th smallest while p_(i) <= alpha / (m - i + 1), then stop
    step = p[order] <= alpha / (m - np.arange(m))
    expected = np.zeros(m, dtype=bool)
    expected[order] = np.cumprod(step).astype(bool)
    assert reject.tolist() == expected.tolist()


def test_holm_rejects_bad_input():
    with pytest.raises(ValueError, match=r"p_values must lie in \[0, 1\], got \[0.1, 1.5\]"):
        holm([0.1, 1.5])
    with pytest.raises(ValueError, match="p_values must be a non-empty 1-D"):
        holm([])
    with pytest.raises(ValueError, match="alpha must lie strictly between 0 and 1, got 5.0"):
        holm([0.1], alpha=5)


# --------------------------------------------------------------------------- IQM and normalisation


def test_iqm_of_known_arrays():
    assert iqm(np.arange(1.0, 9.0)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert iqm(np.arange(1.0, 9.0).reshape(4, 2)) == pytest.approx(4.5)  # over all runs x tasks
    assert iqm([1.0, 2.0, 3.0, 1000.0]) == pytest.approx(2.5)  # an outlying run is cut
    x = np.random.default_rng(0).normal(size=(7, 3))
    assert iqm(x) == pytest.approx(float(stats.trim_mean(x.ravel(), 0.25)))
    with pytest.raises(ValueError, match="scores must hold at least one value"):
        iqm([])


def test_stratified_bootstrap_interval():
    rng = np.random.default_rng(1)
    few = rng.normal(0.0, 1.0, size=(5, 3))
    many = rng.normal(0.0, 1.0, size=(80, 3))
    out = stratified_bootstrap_ci(few, iqm, reps=300)
    assert isinstance(out, BootstrapInterval) and (out.level, out.reps) == (0.95, 300)
    assert out.estimate == pytest.approx(iqm(few))
    assert out.low <= out.estimate <= out.high
    wide = out.high - out.low
    narrow = stratified_bootstrap_ci(many, iqm, reps=300)
    assert narrow.high - narrow.low < wide / 2
    assert stratified_bootstrap_ci(few, iqm, reps=300) == out  # same seed, same interval
    assert stratified_bootstrap_ci(few, iqm, reps=300, seed=1) != out
    half = stratified_bootstrap_ci(few, iqm, reps=300, level=0.5)
    assert out.low < half.low <= half.high < out.high


def test_stratified_bootstrap_of_the_mean_is_close_to_the_normal_interval():
    x = np.random.default_rng(2).normal(5.0, 2.0, size=(400, 1))
    out = stratified_bootstrap_ci(x, np.mean, reps=2000)
    half = stats.norm.ppf(0.975) * x.std() / np.sqrt(400)
    assert out.estimate == pytest.approx(float(x.mean()))
    assert out.low == pytest.approx(x.mean() - half, abs=0.1 * half)
    assert out.high == pytest.approx(x.mean() + half, abs=0.1 * half)


def test_stratified_bootstrap_resamples_runs_within_each_task():
    scores = np.column_stack([np.zeros(6), np.full(6, 10.0), np.arange(6.0)])
    seen = []

    def column_means(a):
        seen.append(a.shape)
        return float(a[:, 0].mean() + a[:, 1].mean())  # 10 in every replicate if tasks stay apart

    out = stratified_bootstrap_ci(scores, column_means, reps=200)
    assert (out.estimate, out.low, out.high) == (10.0, 10.0, 10.0)
    assert set(seen) == {(6, 3)}
    third = stratified_bootstrap_ci(scores, lambda a: float(a[:, 2].mean()), reps=200)
    assert 0.0 < third.low < 2.5 < third.high < 5.0


def test_stratified_bootstrap_rejects_bad_input():
    with pytest.raises(ValueError, match=r"scores must have shape \(runs, tasks\).*got shape \(4,\)"):
        stratified_bootstrap_ci(np.ones(4), iqm)
    with pytest.raises(ValueError, match=r"scores needs at least 2 runs \(rows\), got shape \(1, 3\)"):
        stratified_bootstrap_ci(np.ones((1, 3)), iqm)
    with pytest.raises(ValueError, match="reps must be a positive integer, got 0"):
        stratified_bootstrap_ci(np.ones((3, 2)), iqm, reps=0)
    with pytest.raises(ValueError, match="level must lie strictly between 0 and 1, got 1.0"):
        stratified_bootstrap_ci(np.ones((3, 2)), iqm, level=1.0)
    with pytest.raises(ValueError, match="statistic must be callable"):
        stratified_bootstrap_ci(np.ones((3, 2)), 3.0)


# --------------------------------------------------------------------------- probability of improvement


def _poi_brute_force(x, y):
    per_task = []
    for t in range(x.shape[1]):
        total = 0.0
        for xi in x[:, t]:
            for yj in y[:, t]:
                total += 1.0 if xi > yj else 0.5 if xi == yj else 0.0
        per_task.append(total / (x.shape[0] * y.shape[0]))
    return sum(per_task) / len(per_task)


def test_probability_of_improvement_against_a_double_loop_and_mann_whitney():
    rng = np.random.default_rng(4)
    x = rng.integers(0, 6, size=(7, 4)).astype(float)  # small integers: many ties
    y = rng.integers(0, 6, size=(5, 4)).astype(float)
    p = probability_of_improvement(x, y)
    assert p == pytest.approx(_poi_brute_force(x, y))
    u = [stats.mannwhitneyu(x[:, t], y[:, t]).statistic / (7 * 5) for t in range(4)]
    assert p == pytest.approx(float(np.mean(u)))
    assert probability_of_improvement(y, x) == pytest.approx(1.0 - p)


def test_probability_of_improvement_extremes():
    x = np.random.default_rng(5).normal(size=(6, 3))
    assert probability_of_improvement(x, x) == pytest.approx(0.5)
    assert probability_of_improvement(x + 100.0, x) == 1.0
    assert probability_of_improvement(x, x + 100.0) == 0.0
    assert probability_of_improvement([[1.0, 0.0]], [[0.0, 0.0]]) == pytest.approx(0.75)  # (1 + 0.5) / 2


def test_probability_of_improvement_interval():
    rng = np.random.default_rng(6)
    x, y = rng.normal(0.5, 1.0, size=(10, 3)), rng.normal(0.0, 1.0, size=(8, 3))
    out = probability_of_improvement_ci(x, y, reps=500)
    assert out.estimate == pytest.approx(probability_of_improvement(x, y))
    assert 0.0 <= out.low <= out.estimate <= out.high <= 1.0
    assert probability_of_improvement_ci(x, y, reps=500) == out
    x_many, y_many = rng.normal(0.5, 1.0, size=(80, 3)), rng.normal(0.0, 1.0, size=(80, 3))
    many = probability_of_improvement_ci(x_many, y_many, reps=500)
    assert many.high - many.low < (out.high - out.low) / 2
    far = probability_of_improvement_ci(x + 100.0, y, reps=200)
    assert (far.estimate, far.low, far.high) == (1.0, 1.0, 1.0)


def test_probability_of_improvement_rejects_bad_input():
    with pytest.raises(
        ValueError, match=r"x and y must have the same number of tasks.*\(3, 2\) and \(3, 3\)"
    ):
        probability_of_improvement(np.ones((3, 2)), np.ones((3, 3)))
    with pytest.raises(ValueError, match=r"y must have shape \(runs, tasks\)"):
        probability_of_improvement(np.ones((3, 2)), np.ones(3))
    with pytest.raises(ValueError, match=r"x needs at least 2 runs \(rows\), got shape \(1, 2\)"):
        probability_of_improvement_ci(np.ones((1, 2)), np.ones((3, 2)))
    with pytest.raises(ValueError, match="x must be finite"):
        probability_of_improvement([[np.inf]], [[0.0]])
