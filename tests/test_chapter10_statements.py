"""What chapter 10's prose says the committed runs of the paper's Fig. 5 show, recomputed from the
records: each test is one bullet of "What the committed runs show" and fails when the runs stop
showing it (the chapter's text must then change with them)."""

from __future__ import annotations

import numpy as np
import pytest

from mcs.comparisons import sweep_claims
from mcs.config import ScenarioConfig
from mcs.experiments import BUDGETS, METHODS, RUNS_DIR, load_results
from mcs.plotting import point_stats, select_records

BUDGET = BUDGETS["paper"]
FIG5 = BUDGET.fig5_num_uavs
VARIANTS = ("ckan-happo", "cnn-happo", "mlp-happo")
PROCESSED, OBJECTIVE = "processed_mbit_mean", "objective_mbit_mean"
DEFAULT_UAVS = ScenarioConfig().num_uavs  # the default point of Fig. 5 has no scenario override


@pytest.fixture(scope="module")
def records():
    records = load_results(RUNS_DIR, budget=BUDGET.name)
    runs = [(r["method"], r["scenario"].get("num_uavs", DEFAULT_UAVS), r["seed"]) for r in records
            if r["method"] in METHODS and not r.get("trainer") and set(r["scenario"]) <= {"num_uavs"}]
    assert len(set(runs)) == len(METHODS) * len(FIG5) * BUDGET.point_seeds, "the paper's Fig. 5 is not complete"
    return records


@pytest.fixture(scope="module")
def claims(records):
    return sweep_claims(records, FIG5, BUDGET.fig6_uav_cpu_hz, ScenarioConfig().uav_cpu_hz)


def _means(records, metric):
    """method -> the mean over seeds at U = 1..6."""
    return {m: means for m, (_, means, _, counts) in point_stats(records, "num_uavs", DEFAULT_UAVS, metric).items()
            if list(counts) == [BUDGET.point_seeds] * len(FIG5)}


def _row(rows, claim, metric):
    return next(r for r in rows if r["claim"] == claim and r["metric"] == metric)


def test_more_uavs_help_with_diminishing_returns_under_the_processed_data(records, claims):
    means = _means(records, PROCESSED)
    for method in VARIANTS:
        gains = np.diff(means[method])
        assert 214 <= round(means[method][-1] - means[method][0]) <= 221
        assert 59 <= round(gains[0]) <= 61 and 30 <= round(gains[-1]) <= 37
        assert gains[2] < gains[3]  # 3 -> 4 UAVs gains less than 4 -> 5
    assert np.diff(means["heuristic"])[2] < np.diff(means["heuristic"])[3]
    for row in claims["fig5_trends"]:
        if row["method"] in VARIANTS:
            expected = "no difference shown" if (row["kind"], row["metric"]) == ("diminishing", OBJECTIVE) else "a > b"
            assert row["verdict"] == expected, row["claim"]
            assert row["kind"] == "diminishing" or row["wins"] == BUDGET.point_seeds
    heuristic = np.diff(_means(records, OBJECTIVE)["heuristic"])
    assert round(heuristic[0]) == 160 and round(heuristic[-1]) == 180


def test_the_papers_ordering_is_not_shown_at_any_number_of_uavs(records, claims):
    means = _means(records, PROCESSED)
    spread = np.max([means[m] for m in VARIANTS], axis=0) - np.min([means[m] for m in VARIANTS], axis=0)
    assert np.all(spread < 6) and np.all(spread / means["ckan-happo"] < 0.006)
    ordering = [r for r in claims["fig5_order"] if (r["a"], r["b"]) in (("ckan-happo", "cnn-happo"),
                                                                     ("cnn-happo", "mlp-happo"))]
    assert len(ordering) == 24 and {r["verdict"] for r in ordering} == {"no difference shown"}
    at_3 = _row(ordering, "CKAN-HAPPO vs CNN-HAPPO at U=3", PROCESSED)
    assert at_3["wins"] == 0 and round(at_3["mean"], 1) == -3.4


def test_ckan_happo_against_the_baselines_depends_on_the_metric(records, claims):
    heuristic = _means(records, PROCESSED)["heuristic"]
    for i, u in enumerate(FIG5):
        processed = _row(claims["fig5_order"], f"CKAN-HAPPO vs heuristic at U={u}", PROCESSED)
        assert processed["verdict"] == "a > b" and processed["wins"] == BUDGET.point_seeds
        assert 52 <= round(processed["mean"]) <= 72 and 6 <= round(100 * processed["mean"] / heuristic[i]) <= 8
        for metric in (PROCESSED, OBJECTIVE):
            sb3 = _row(claims["fig5_order"], f"CKAN-HAPPO vs SB3 PPO (centralised) at U={u}", metric)
            assert sb3["verdict"] == "a > b" and sb3["wins"] == BUDGET.point_seeds and round(sb3["mean"]) >= 330
    objective = _means(records, OBJECTIVE)
    for i, u in enumerate(FIG5):
        row = _row(claims["fig5_order"], f"CKAN-HAPPO vs heuristic at U={u}", OBJECTIVE)
        if u == DEFAULT_UAVS:
            assert row["verdict"] == "no difference shown" and row["low"] < 0 < row["high"]
        else:
            assert row["wins"] == 0 and 53 <= round(-row["mean"]) <= 133
            assert 3 <= round(-100 * row["mean"] / objective["ckan-happo"][i]) <= 9


def test_the_heuristic_does_more_of_what_only_the_objective_counts(records):
    for u in FIG5:
        scenario = {} if u == DEFAULT_UAVS else {"num_uavs": u}
        rate = {m: {c: np.mean([r["evaluation"][f"violation_rate_{c}"] for r in select_records(records, m, scenario)])
                    for c in ("uav_idle_cpu", "user_energy")} for m in ("heuristic", *VARIANTS)}
        assert rate["heuristic"]["uav_idle_cpu"] >= 0.92
        assert all(0.78 <= rate[m]["uav_idle_cpu"] <= 0.84 for m in VARIANTS)
        assert 0.0015 <= rate["heuristic"]["user_energy"] <= 0.08
        assert all(rate[m]["user_energy"] < 0.001 for m in VARIANTS)
