"""What chapter 10's prose says the committed runs show (the paper's Fig. 5 and Fig. 6, the aggregate
over both, and the study of a larger network), recomputed from the records: each test is one statement
of the text and fails when the runs stop showing it (the chapter's text must then change with them)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mcs.analysis.stats import iqm, probability_of_improvement_ci, stratified_bootstrap_ci
from mcs.experiments import (
    BUDGETS,
    LARGE_METHODS,
    LEARNED_METHODS,
    METHODS,
    RUNS_DIR,
    large_study_points,
    load_results,
)
from mcs.experiments.methods import label
from mcs.model.config import ScenarioConfig
from mcs.reports import comparisons, report
from mcs.reports.comparisons import (
    complete_points,
    holm_verdicts,
    network_claims,
    relative_scores,
    scenario_pairs,
    sweep_claims,
)
from mcs.reports.plotting import point_stats, select_records

BUDGET = BUDGETS["paper"]
FIG5 = BUDGET.fig5_num_uavs
VARIANTS = ("ckan-happo", "cnn-happo", "mlp-happo")
PROCESSED, OBJECTIVE = "processed_mbit_mean", "objective_mbit_mean"
CHAPTER = Path(__file__).resolve().parent.parent / "notebooks" / "10_uavs_and_cpu_frequency.ipynb"
FIG6 = BUDGET.fig6_uav_cpu_hz
DEFAULT_UAVS = ScenarioConfig().num_uavs  # the default point of Fig. 5 has no scenario override
DEFAULT_HZ = ScenarioConfig().uav_cpu_hz  # nor that of Fig. 6: the two are the same runs


@pytest.fixture(scope="module")
def records():
    records = load_results(RUNS_DIR, budget=BUDGET.name)
    runs = [
        (r["method"], r["scenario"].get("num_uavs", DEFAULT_UAVS), r["seed"])
        for r in records
        if r["method"] in METHODS and not r.get("trainer") and set(r["scenario"]) <= {"num_uavs"}
    ]
    assert len(set(runs)) == len(METHODS) * len(FIG5) * BUDGET.point_seeds, (
        "the paper's Fig. 5 is not complete"
    )
    runs = [
        (r["method"], r["scenario"].get("uav_cpu_hz", DEFAULT_HZ), r["seed"])
        for r in records
        if r["method"] in METHODS and not r.get("trainer") and set(r["scenario"]) <= {"uav_cpu_hz"}
    ]
    assert len(set(runs)) == len(METHODS) * len(FIG6) * BUDGET.point_seeds, (
        "the paper's Fig. 6 is not complete"
    )
    return records


@pytest.fixture(scope="module")
def claims(records):
    return sweep_claims(records, FIG5, BUDGET.fig6_uav_cpu_hz, ScenarioConfig().uav_cpu_hz)


def _means(records, metric, parameter="num_uavs"):
    """method -> the mean over seeds at every point of the paper's Fig. 5 (``num_uavs``: U = 1..6) or
    Fig. 6 (``uav_cpu_hz``: 2..10 GHz), for the methods with every seed at every point."""
    default, values = {"num_uavs": (DEFAULT_UAVS, FIG5), "uav_cpu_hz": (DEFAULT_HZ, FIG6)}[parameter]
    return {
        m: means
        for m, (_, means, _, counts) in point_stats(records, parameter, default, metric).items()
        if list(counts) == [BUDGET.point_seeds] * len(values)
    }


def _chapter_cells():
    return json.loads(CHAPTER.read_text())["cells"]


def _habits(records, scenario, methods=("heuristic", *VARIANTS), constraints=("uav_idle_cpu", "user_energy")):
    """method -> {constraint: its mean violation rate over seeds} at one point (by default the two
    habits that only the objective counts)."""
    return {
        m: {
            c: np.mean([r["evaluation"][f"violation_rate_{c}"] for r in select_records(records, m, scenario)])
            for c in constraints
        }
        for m in methods
    }


def _ghz(hz):
    return f"{hz / 1e9:.0f} GHz"


def _spread(means):
    """The largest minus the smallest of the three variants' means, at each point."""
    return np.max([means[m] for m in VARIANTS], axis=0) - np.min([means[m] for m in VARIANTS], axis=0)


def _ordering(rows):
    """The rows of the paper's ordering: CKAN-HAPPO vs CNN-HAPPO and CNN-HAPPO vs MLP-HAPPO."""
    return [r for r in rows if (r["a"], r["b"]) in (("ckan-happo", "cnn-happo"), ("cnn-happo", "mlp-happo"))]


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
            expected = (
                "no difference shown"
                if (row["kind"], row["metric"]) == ("diminishing", OBJECTIVE)
                else "a > b"
            )
            assert row["verdict"] == expected, row["claim"]
            assert row["kind"] == "diminishing" or row["wins"] == BUDGET.point_seeds
    heuristic = np.diff(_means(records, OBJECTIVE)["heuristic"])
    assert round(heuristic[0]) == 160 and round(heuristic[-1]) == 180


def test_the_papers_ordering_is_not_shown_at_any_number_of_uavs(records, claims):
    means = _means(records, PROCESSED)
    assert np.all(_spread(means) < 6) and np.all(_spread(means) / means["ckan-happo"] < 0.006)
    ordering = _ordering(claims["fig5_order"])
    assert len(ordering) == 24 and {r["verdict"] for r in ordering} == {"no difference shown"}
    at_3 = _row(ordering, "CKAN-HAPPO vs CNN-HAPPO at U=3", PROCESSED)
    assert at_3["wins"] == 0 and round(at_3["mean"], 1) == -3.4


def test_ckan_happo_against_the_baselines_depends_on_the_metric(records, claims):
    heuristic = _means(records, PROCESSED)["heuristic"]
    for i, u in enumerate(FIG5):
        processed = _row(claims["fig5_order"], f"CKAN-HAPPO vs heuristic at U={u}", PROCESSED)
        assert processed["verdict"] == "a > b" and processed["wins"] == BUDGET.point_seeds
        assert (
            52 <= round(processed["mean"]) <= 72 and 6 <= round(100 * processed["mean"] / heuristic[i]) <= 8
        )
        for metric in (PROCESSED, OBJECTIVE):
            sb3 = _row(claims["fig5_order"], f"CKAN-HAPPO vs SB3 PPO (centralised) at U={u}", metric)
            assert (
                sb3["verdict"] == "a > b" and sb3["wins"] == BUDGET.point_seeds and round(sb3["mean"]) >= 330
            )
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
        rate = _habits(records, {} if u == DEFAULT_UAVS else {"num_uavs": u})
        assert rate["heuristic"]["uav_idle_cpu"] >= 0.92
        assert all(0.78 <= rate[m]["uav_idle_cpu"] <= 0.84 for m in VARIANTS)
        assert 0.0015 <= rate["heuristic"]["user_energy"] <= 0.08
        assert all(rate[m]["user_energy"] < 0.001 for m in VARIANTS)


def test_more_uav_cpu_helps_and_saturates_under_the_processed_data(records, claims):
    means = _means(records, PROCESSED, "uav_cpu_hz")
    for method in VARIANTS:
        gains = np.diff(means[method])
        assert 139 <= round(means[method][-1] - means[method][0]) <= 142
        assert np.all(np.diff(gains) < 0)  # each 2 GHz step adds less than the one before it
        assert 58 <= round(gains[0]) <= 60 and 19 <= round(gains[-1]) <= 20
    heuristic = np.diff(means["heuristic"])
    assert (
        round(heuristic[0]) == 44
        and 4 <= np.round(heuristic[1:]).min()
        and np.round(heuristic[1:]).max() <= 14
    )
    for row in claims["fig6_trends"]:
        if row["method"] in VARIANTS and row["metric"] == PROCESSED:
            assert row["verdict"] == "a > b", row["claim"]
            assert row["kind"] == "diminishing" or row["wins"] == BUDGET.point_seeds


def test_under_the_objective_only_ckan_happo_saturates(records, claims):
    for row in claims["fig6_trends"]:
        if row["method"] in VARIANTS and row["metric"] == OBJECTIVE:
            kept = row["kind"] == "increase" or row["method"] == "ckan-happo"
            assert row["verdict"] == ("a > b" if kept else "no difference shown"), row["claim"]
            if row["kind"] == "increase":
                assert 780 <= round(row["mean"]) <= 831
    means = _means(records, OBJECTIVE, "uav_cpu_hz")
    assert (
        np.allclose(np.diff(means["random"]), np.diff(means["random"])[0])
        and round(np.diff(means["random"])[0]) == 197
    )
    heuristic = np.round(np.diff(means["heuristic"]))
    assert heuristic[2] == 96 and sorted(heuristic[[0, 1, 3]]) == [272, 287, 291]


def test_the_papers_ordering_is_not_shown_at_any_frequency(records, claims):
    means = _means(records, PROCESSED, "uav_cpu_hz")
    assert np.all(_spread(means) < 3) and np.all(_spread(means) / means["ckan-happo"] < 0.003)
    ordering = _ordering(claims["fig6_order"])
    assert len(ordering) == 16 and {r["verdict"] for r in ordering} == {"no difference shown"}
    at_4 = _row(ordering, "CKAN-HAPPO vs CNN-HAPPO at 4 GHz", OBJECTIVE)
    assert at_4["wins"] == BUDGET.point_seeds and round(at_4["mean"]) == 20


def test_ckan_happo_against_the_baselines_over_the_frequency(records, claims):
    rows = {hz: claims["fig6_order"] if hz != DEFAULT_HZ else claims["fig5_order"] for hz in FIG6}
    name = {hz: _ghz(hz) if hz != DEFAULT_HZ else f"U={DEFAULT_UAVS}" for hz in FIG6}
    processed = [_row(rows[hz], f"CKAN-HAPPO vs heuristic at {name[hz]}", PROCESSED) for hz in FIG6]
    assert all(r["wins"] == BUDGET.point_seeds for r in processed)
    assert [round(r["mean"]) for r in processed] == [7, 22, 48, 58, 74]
    assert [r["verdict"] for r in processed] == ["no difference shown"] + ["a > b"] * 4
    heuristic = _means(records, PROCESSED, "uav_cpu_hz")["heuristic"]
    assert [round(100 * r["mean"] / h) for r, h in zip(processed[1:], heuristic[1:], strict=True)] == [
        2,
        5,
        6,
        7,
    ]
    objective, ckan = (
        [_row(rows[hz], f"CKAN-HAPPO vs heuristic at {name[hz]}", OBJECTIVE) for hz in FIG6],
        _means(records, OBJECTIVE, "uav_cpu_hz")["ckan-happo"],
    )
    for i, row in enumerate(objective):
        if FIG6[i] in (4e9, 6e9, 10e9):
            assert row["verdict"] == "a < b" and row["wins"] == 0 and 30 <= round(-row["mean"]) <= 110
            assert 2 <= round(-100 * row["mean"] / ckan[i]) <= 7
        else:
            assert row["verdict"] == "no difference shown"
    sb3 = [
        _row(rows[hz], f"CKAN-HAPPO vs SB3 PPO (centralised) at {name[hz]}", m)
        for hz in FIG6
        for m in (PROCESSED, OBJECTIVE)
    ]
    assert all(r["verdict"] == "a > b" and r["wins"] == BUDGET.point_seeds for r in sb3)
    assert round(min(r["mean"] for r in sb3)) == 310 and round(max(r["mean"] for r in sb3)) == 473


def test_the_habits_over_the_frequency(records):
    rates = [_habits(records, {} if hz == DEFAULT_HZ else {"uav_cpu_hz": hz}) for hz in FIG6]
    idle = {m: [r[m]["uav_idle_cpu"] for r in rates] for m in ("heuristic", *VARIANTS)}
    energy = {m: [r[m]["user_energy"] for r in rates] for m in ("heuristic", *VARIANTS)}
    assert round(100 * min(idle["heuristic"])) == 65 and round(100 * max(idle["heuristic"])) == 98
    for m in VARIANTS:
        assert np.all(np.diff(idle[m]) > 0) and np.all(np.array(idle["heuristic"]) > idle[m])
    assert (
        round(100 * min(idle[m][0] for m in VARIANTS)) == 58
        and round(100 * max(idle[m][-1] for m in VARIANTS)) == 82
    )
    assert round(100 * min(energy["heuristic"]), 1) == 0.9 and round(100 * max(energy["heuristic"]), 1) == 7.9
    assert max(max(energy[m]) for m in VARIANTS) <= 0.00015


@pytest.fixture(scope="module")
def aggregate(records):
    """metric -> method -> the (seeds, points) scores relative to the heuristic, over the ten points."""
    points = [report.sweep_point("num_uavs", u) for u in FIG5]
    points += [report.sweep_point("uav_cpu_hz", hz) for hz in FIG6 if hz != DEFAULT_HZ]
    assert len(complete_points(records, METHODS, points)) == len(points) == 10
    return {metric: relative_scores(records, METHODS, points, metric) for metric in (PROCESSED, OBJECTIVE)}


def _improvement(scores, x, y):
    interval = probability_of_improvement_ci(scores[x], scores[y])
    return round(interval.estimate, 2), round(interval.low, 2), round(interval.high, 2)


def test_the_aggregate_under_the_processed_data(aggregate):
    scores = aggregate[PROCESSED]
    intervals = [stratified_bootstrap_ci(scores[m], iqm) for m in VARIANTS]
    assert {round(i.estimate, 3) for i in intervals} <= {1.063, 1.064}
    assert max(i.low for i in intervals) <= min(i.high for i in intervals)  # the intervals overlap
    assert _improvement(scores, "ckan-happo", "cnn-happo") == (0.46, 0.35, 0.58)
    assert _improvement(scores, "ckan-happo", "mlp-happo") == (0.40, 0.29, 0.50)
    for baseline in ("heuristic", "sb3-ppo"):  # every run beats every run at its point
        assert np.all(scores["ckan-happo"].min(axis=0) > scores[baseline].max(axis=0))


def test_the_aggregate_under_the_objective(aggregate):
    scores = aggregate[OBJECTIVE]
    assert [round(iqm(scores[m]), 3) for m in VARIANTS] == [0.952, 0.946, 0.945]
    assert (iqm(scores["ckan-happo"]) - iqm(scores["cnn-happo"])) < 0.01
    assert _improvement(scores, "ckan-happo", "cnn-happo") == (0.75, 0.66, 0.84)
    assert _improvement(scores, "ckan-happo", "mlp-happo") == (0.84, 0.76, 0.92)
    assert _improvement(scores, "ckan-happo", "heuristic") == (0.10, 0.04, 0.14)


@pytest.fixture(scope="module")
def study_records(records):
    study = large_study_points(BUDGET.name)
    at_paper = [r for m in LARGE_METHODS for r in select_records(records, m, study["K=20, U=5"])]
    assert len(at_paper) == len(LARGE_METHODS) * BUDGET.point_seeds, (
        "the study's runs at the paper's network are missing"
    )
    return records, study


def test_the_compact_state_changes_nothing_the_runs_can_show(study_records):
    records, study = study_records
    pairs = scenario_pairs(LEARNED_METHODS, study["K=20, U=5"], "compact state")
    family = holm_verdicts(comparisons.claims(records, pairs))
    assert len(family) == 6 and {r["verdict"] for r in family} == {"no difference shown"}
    assert all(0 < r["wins"] < BUDGET.point_seeds for r in family)  # no sign on every seed
    processed = [r for r in family if r["metric"] == PROCESSED]
    assert max(max(-r["low"], r["high"]) for r in processed) <= 6
    level = min(_means(records, PROCESSED)[m][DEFAULT_UAVS - 1] for m in VARIANTS)
    assert max(max(-r["low"], r["high"]) for r in processed) / level < 0.006
    objective = [r for r in family if r["metric"] == OBJECTIVE]
    bound = max(max(-r["low"], r["high"]) for r in objective)
    assert (
        bound <= 53
        and round(100 * bound / min(_means(records, OBJECTIVE)[m][DEFAULT_UAVS - 1] for m in VARIANTS)) == 3
    )


def test_the_methods_that_read_no_state_do_not_change_with_it(study_records):
    records, study = study_records
    for method in ("heuristic", "random"):
        default = {r["seed"]: r["evaluation"] for r in select_records(records, method, None)}
        compact = {r["seed"]: r["evaluation"] for r in select_records(records, method, study["K=20, U=5"])}
        assert len(compact) == BUDGET.point_seeds and all(compact[s] == default[s] for s in compact)


def test_the_heuristic_and_random_at_the_large_network(study_records):
    records, study = study_records
    per_user = {}
    for method in ("heuristic", "random"):
        for name, point in study.items():
            runs = select_records(records, method, point)
            assert len(runs) == BUDGET.point_seeds, (method, name)
            per_user[method, name] = {
                key: [r["evaluation"][key] / (r["config"]["num_users"] if "mbit" in key else 1) for r in runs]
                for key in (
                    PROCESSED,
                    OBJECTIVE,
                    "violation_rate",
                    "violation_rate_data",
                    "violation_rate_area",
                    "violation_rate_separation",
                )
            }
    small, large = study
    for method in ("heuristic", "random"):
        for key in (PROCESSED, OBJECTIVE, "violation_rate"):
            assert np.mean(per_user[method, large][key]) < np.mean(per_user[method, small][key]), (
                method,
                key,
            )
    for name in study:
        for key in (PROCESSED, OBJECTIVE):
            assert np.mean(per_user["heuristic", name][key]) > np.mean(per_user["random", name][key])
        assert (
            np.ptp(per_user["heuristic", name][PROCESSED])
            == 0
            == np.ptp(per_user["heuristic", name][OBJECTIVE])
        )
    for key, rarer in (
        ("violation_rate_data", True),
        ("violation_rate_area", True),
        ("violation_rate_separation", False),
    ):
        assert (np.mean(per_user["random", large][key]) < np.mean(per_user["random", small][key])) == rarer, (
            key
        )


def test_the_learned_methods_at_the_large_network_are_read_only_once_committed(study_records):
    records, study = study_records
    text = " ".join("".join(c["source"]) for c in _chapter_cells() if c["cell_type"] == "markdown").split()
    pending = "The learned methods' runs at the large network are not all committed yet" in " ".join(text)
    seeds = {m: len(select_records(records, m, study["K=100, U=20"])) for m in LEARNED_METHODS}
    assert pending != (set(seeds.values()) == {BUDGET.point_seeds}), (
        "chapter 10: read the large network's runs"
    )
    for row in holm_verdicts(
        network_claims(records, study)
    ):  # a row is judged once its method has every seed
        measured = all(seeds[m] == BUDGET.point_seeds for m in LEARNED_METHODS if label(m) in row["claim"])
        assert (row["verdict"] != "not yet measured") == measured, row["claim"]


def _per_user(records, method, point, key=PROCESSED):
    """A method's score divided by its K, seed by seed (sorted by seed), at one of the study's points."""
    runs = sorted(select_records(records, method, point), key=lambda r: r["seed"])
    assert len(runs) == BUDGET.point_seeds, (method, point)
    return np.array([r["evaluation"][key] / r["config"]["num_users"] for r in runs])


@pytest.fixture(scope="module")
def network_family(study_records):
    """kind -> metric -> {claim's first method: its Holm-judged row} of the study's family."""
    records, study = study_records
    rows = holm_verdicts(network_claims(records, study))
    assert len(rows) == 16 and "not yet measured" not in {r["verdict"] for r in rows}
    family: dict = {}
    for row in rows:
        first = row["claim"].split(" vs ")[0].split("'s lead")[0]
        family.setdefault(row["kind"], {}).setdefault(row["metric"], {})[first] = row
    return family


def test_the_learned_lead_over_the_heuristic_shrinks_with_the_network(study_records, network_family):
    records, study = study_records
    small, large = study
    runs = {
        (m, name): _per_user(records, m, point)
        for m in (*LEARNED_METHODS, "heuristic")
        for name, point in study.items()
    }
    mean = {key: np.mean(values) for key, values in runs.items()}
    at_small = [mean[m, small] - mean["heuristic", small] for m in LEARNED_METHODS]
    assert (round(min(at_small), 1), round(max(at_small), 1)) == (3.0, 3.0)
    assert all(np.all(runs[m, small] > runs["heuristic", small]) for m in LEARNED_METHODS)  # every seed
    lead = network_family["lead"][PROCESSED]
    assert all(r["verdict"] == "a < b" and r["wins"] == 0 for r in lead.values())
    assert (
        round(-max(r["mean"] for r in lead.values()), 1),
        round(-min(r["mean"] for r in lead.values()), 1),
    ) == (2.8, 3.4)
    level = mean["heuristic", large]
    assert round(level, 1) == 47.8
    assert (
        round(-100 * max(r["mean"] for r in lead.values()) / level),
        round(-100 * min(r["mean"] for r in lead.values()) / level),
    ) == (6, 7)
    growth = network_family["growth"][PROCESSED]
    assert all(r["verdict"] == "a < b" and r["wins"] == 0 for r in growth.values())
    assert (
        round(-max(r["mean"] for r in growth.values()), 1),
        round(-min(r["mean"] for r in growth.values()), 1),
    ) == (5.8, 6.3)
    drop = mean["heuristic", small] - level
    assert (round(drop, 1), round(100 * drop / mean["heuristic", small], 1)) == (2.8, 5.5)
    learned = [mean[m, small] - mean[m, large] for m in LEARNED_METHODS]
    shares = [(mean[m, small] - mean[m, large]) / mean[m, small] for m in LEARNED_METHODS]
    assert (round(min(learned), 1), round(max(learned), 1)) == (8.6, 9.1)
    assert (round(100 * min(shares)), round(100 * max(shares))) == (16, 17)


def test_under_the_objective_the_heuristic_stays_ahead_at_both_networks(study_records, network_family):
    records, study = study_records
    small = study["K=20, U=5"]
    heuristic = np.mean(_per_user(records, "heuristic", small, OBJECTIVE))
    behind = [heuristic - np.mean(_per_user(records, m, small, OBJECTIVE)) for m in LEARNED_METHODS]
    assert (round(min(behind), 1), round(max(behind), 1)) == (0.8, 2.0)
    lead = network_family["lead"][OBJECTIVE]
    assert all(r["wins"] == 0 for r in lead.values())
    assert (
        round(-max(r["mean"] for r in lead.values()), 1),
        round(-min(r["mean"] for r in lead.values()), 1),
    ) == (5.0, 10.7)
    assert {label(m): lead[label(m)]["verdict"] for m in LEARNED_METHODS} == {
        "CKAN-HAPPO": "a < b",
        "CNN-HAPPO": "a < b",
        "MLP-HAPPO": "a < b",
    }
    growth = network_family["growth"][OBJECTIVE]
    assert {label(m): growth[label(m)]["verdict"] for m in LEARNED_METHODS} == {
        "CKAN-HAPPO": "no difference shown",
        "CNN-HAPPO": "a < b",
        "MLP-HAPPO": "a < b",
    }


def test_the_actor_at_the_large_network(study_records, network_family):
    order = network_family["order"]
    ckan_cnn = [order[m]["CKAN-HAPPO"] for m in (PROCESSED, OBJECTIVE)]
    cnn_mlp = [order[m]["CNN-HAPPO"] for m in (PROCESSED, OBJECTIVE)]
    assert [(r["verdict"], r["wins"], round(r["mean"], 1)) for r in ckan_cnn] == [
        ("a < b", 0, -0.6),
        ("no difference shown", 5, 3.3),
    ]
    assert [(r["verdict"], r["wins"], round(r["mean"], 1)) for r in cnn_mlp] == [
        ("no difference shown", 3, 0.4),
        ("no difference shown", 5, 2.4),
    ]
    records, study = study_records
    means = [np.mean(_per_user(records, m, study["K=100, U=20"])) for m in LEARNED_METHODS]
    assert (
        round(max(means) - min(means), 1) == 0.6 and round(100 * (max(means) - min(means)) / min(means)) == 1
    )


def test_the_large_networks_runs_were_still_improving(study_records):
    records, study = study_records
    changes = {
        name: [report.run_convergence(r) for r in runs]
        for name, runs in report.network_groups(records, LEARNED_METHODS, study).items()
    }
    large = {name: c for name, c in changes.items() if name.endswith("K=100, U=20")}
    assert all(c > 0 for cs in large.values() for c in cs)
    failing = {(name, round(100 * c, 1)) for name, cs in large.items() for c in cs if c >= 0.02}
    assert failing == {("CNN-HAPPO, K=100, U=20", 2.3)}
    for m in LEARNED_METHODS:
        assert np.mean(changes[f"{label(m)}, K=100, U=20"]) > np.mean(changes[f"{label(m)}, K=20, U=5"])
    means = {name: round(100 * np.mean(c), 1) for name, c in changes.items()}
    assert (
        min(v for n, v in means.items() if "K=100" in n),
        max(v for n, v in means.items() if "K=100" in n),
    ) == (0.8, 1.0)
    assert (
        min(v for n, v in means.items() if "K=20," in n),
        max(v for n, v in means.items() if "K=20," in n),
    ) == (0.5, 0.6)


def test_the_violations_at_the_large_network(study_records):
    records, study = study_records

    def rates(name, methods):  # in percent
        habits = _habits(
            records, study[name], methods, ("user_energy", "data", "area", "separation", "uav_idle_cpu")
        )
        return {m: {c: 100 * rate for c, rate in per_method.items()} for m, per_method in habits.items()}

    large, small = rates("K=100, U=20", (*LEARNED_METHODS, "heuristic")), rates("K=20, U=5", LEARNED_METHODS)
    learned = [large[m] for m in LEARNED_METHODS]
    assert max(r["user_energy"] for r in learned) <= 0.01 and round(max(r["data"] for r in learned), 1) == 0.3
    assert (round(large["heuristic"]["user_energy"], 1), round(large["heuristic"]["data"], 1)) == (7.5, 1.1)
    assert (round(min(r["area"] for r in learned), 1), round(max(r["area"] for r in learned), 1)) == (
        0.4,
        0.7,
    )
    assert (
        round(min(r["separation"] for r in learned), 1),
        round(max(r["separation"] for r in learned), 1),
    ) == (0.8, 1.0)
    assert (round(large["heuristic"]["area"], 2), round(large["heuristic"]["separation"], 2)) == (0.02, 0.08)
    assert all(large[m]["separation"] > small[m]["separation"] for m in LEARNED_METHODS)
    assert all(large[m]["area"] < small[m]["area"] for m in LEARNED_METHODS)
    assert (
        round(min(r["uav_idle_cpu"] for r in learned)),
        round(max(r["uav_idle_cpu"] for r in learned)),
    ) == (84, 89)
    assert all(large[m]["uav_idle_cpu"] > small[m]["uav_idle_cpu"] for m in LEARNED_METHODS)
    assert (
        round(min(r["uav_idle_cpu"] for r in small.values())),
        round(max(r["uav_idle_cpu"] for r in small.values())),
    ) == (78, 79)
