"""mcs.reports.comparisons on synthetic records: pairing by seed, Holm's verdicts, the tables' numbers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from mcs.reports.comparisons import (
    Arm,
    aggregate_table,
    comparison_table,
    complete_points,
    conclusions_table,
    contrast_claim,
    holm_verdicts,
    improvement_table,
    kept_claims,
    optimality_table,
    ordering_claims,
    overall_verdict,
    paired_claim,
    relative_scores,
    sweep_claims,
    trend_claims,
    violation_type_table,
)


def _record(method, seed, processed, objective=None, scenario=None, **violations):
    evaluation = {
        "processed_mbit_mean": processed,
        "objective_mbit_mean": processed + 10.0 if objective is None else objective,
    }
    for name in ("user_energy", "data", "uav_energy", "area", "separation", "uav_idle_cpu"):
        evaluation[f"violation_rate_{name}"] = violations.get(name, 0.0)
    return {
        "method": method,
        "seed": seed,
        "scenario": scenario or {},
        "trainer": {},
        "evaluation": evaluation,
    }


def test_paired_claim_pairs_by_seed_and_ignores_unpaired_runs():
    # the seed effect is large and shared; a is 2 above b on every seed
    records = [_record("a", s, 100.0 * s + 2.0) for s in range(5)]
    records += [_record("b", s, 100.0 * s + (0.5 if s % 2 else -0.5)) for s in range(6)]  # seed 5 unpaired
    row = paired_claim("a > b", Arm("a"), Arm("b"), records)
    assert row["n"] == 5 and row["wins"] == 5
    d = np.array([2.0 - (0.5 if s % 2 else -0.5) for s in range(5)])
    assert row["mean"] == pytest.approx(d.mean())
    assert row["p"] == pytest.approx(stats.ttest_rel(d, np.zeros(5)).pvalue)
    assert row["low"] > 0  # the unpaired (Welch) interval would contain 0 with this seed effect
    objective = paired_claim("a > b", Arm("a"), Arm("b"), records, metric="objective_mbit_mean")
    assert objective["mean"] == pytest.approx(row["mean"])
    with pytest.raises(ValueError, match="metric must be one of"):
        paired_claim("x", Arm("a"), Arm("b"), records, metric="reward")


def test_contrast_claim_weights_each_seed_and_reads_final_rewards():
    records = [_record("a", s, 10.0 * s + s * s, scenario={"num_uavs": 1}) for s in range(5)]
    records += [_record("a", s, 10.0 * s + 3.0, scenario={"num_uavs": 2}) for s in range(5)]
    records += [_record("a", s, 10.0 * s + 4.0) for s in range(4)]  # seed 4 missing here
    terms = [
        (1.0, Arm("a", scenario={"num_uavs": 2})),
        (-1.0, Arm("a", scenario={"num_uavs": 1})),
        (-1.0, Arm("a")),
        (1.0, Arm("a", scenario={"num_uavs": 2})),
    ]
    row = contrast_claim("c", terms, records)
    contrast = np.array([2 * 3.0 - s * s - 4.0 for s in range(4)])  # the seed effect 10 s cancels
    assert row["n"] == 4 and row["wins"] == int(np.sum(contrast > 0))
    assert row["mean"] == pytest.approx(contrast.mean())
    assert row["p"] == pytest.approx(stats.ttest_1samp(contrast, 0.0).pvalue)
    for r, s in zip(records[:5], range(5), strict=True):
        r["curves"] = {"user_reward": np.arange(100.0) + s}
    assert contrast_claim("r", [(1.0, Arm("a", scenario={"num_uavs": 1}))], records, "user_reward")[
        "mean"
    ] == pytest.approx(np.mean(np.arange(90.0, 100.0)) + 2.0)  # the mean of the last 10% of each curve
    with pytest.raises(ValueError, match="split must be one of"):
        contrast_claim("c", terms, records, split="test")
    with pytest.raises(ValueError, match="terms must hold"):
        contrast_claim("c", [], records)


def _sweep_records(gain):
    """Methods at U = 1..5 (U = 5 is the default point) whose processed data is ``gain(method, U)``
    plus a seed effect shared by all and a small noise of each method and seed."""
    records = []
    for i, method in enumerate(("ckan-happo", "cnn-happo", "mlp-happo", "heuristic", "sb3-ppo", "random")):
        for u in (1, 2, 3, 4, 5):
            point = {} if u == 5 else {"num_uavs": u}
            noise = [
                0.1 * (s % 2) * u * u + 0.2 * ((s + 1) * (i + 1) % 7) for s in range(5)
            ]  # the same at each U
            records += [
                _record(method, s, gain(method, u) + 50.0 * s + noise[s], scenario=point) for s in range(5)
            ]
    return records


def test_trend_and_ordering_claims_pair_the_points_by_seed():
    offset = {
        "ckan-happo": 100.0,
        "cnn-happo": 100.0,
        "mlp-happo": 100.0,
        "heuristic": 50.0,
        "sb3-ppo": 0.0,
        "random": -50.0,
    }
    records = _sweep_records(lambda m, u: offset[m] + 100.0 * np.log(u))  # increasing and concave
    trends = holm_verdicts(trend_claims(records, "num_uavs", (1, 2, 3, 4, 5)))
    assert len(trends) == 6 * 2 * 2
    assert all(r["verdict"] == "a > b" for r in trends)  # every method increases, with diminishing gains
    increase = next(r for r in trends if r["method"] == "ckan-happo" and r["kind"] == "increase")
    assert increase["claim"] == "CKAN-HAPPO: P(U=5) > P(U=1)"
    assert increase["mean"] == pytest.approx(100.0 * np.log(5) + 0.1 * 24 * 2 / 5)
    orderings = holm_verdicts(ordering_claims(records, "num_uavs", (1, 2, 3, 4, 5), skip=(3,)))
    assert len(orderings) == 4 * 4 * 2 and all("U=3" not in r["claim"] for r in orderings)
    by_pair = {(r["a"], r["b"]): r["verdict"] for r in orderings}
    assert by_pair[("ckan-happo", "cnn-happo")] == "no difference shown"
    assert by_pair[("ckan-happo", "heuristic")] == "a > b"
    table = conclusions_table({"more UAVs": trends}, orderings)
    assert table.columns == ("conclusion", "processed", "rows", "objective", "rows")
    cells = {row[0]: row[1:] for row in table.rows}
    assert cells["more UAVs, increase"][0] == "reproduced" and cells["more UAVs, increase"][1] == "3: a > b 3"
    assert cells["CKAN > CNN > MLP at every point"][0] == "not reproduced"
    with pytest.raises(ValueError, match="at least 3 points"):
        trend_claims(records, "num_uavs", (1, 2))


def test_sweep_claims_judge_both_sweeps_as_one_family():
    records = _sweep_records(lambda m, u: 100.0 * np.log(u))
    for r in [r for r in records if not r["scenario"]]:  # the default point is also Fig. 6's 8 GHz
        for hz in (2e9, 4e9):
            records.append(
                {
                    **r,
                    "scenario": {"uav_cpu_hz": hz},
                    "evaluation": {
                        **r["evaluation"],
                        "processed_mbit_mean": r["evaluation"]["processed_mbit_mean"]
                        - 20.0 * (8e9 - hz) / 1e9,
                    },
                }
            )
    claims = sweep_claims(records, (1, 2, 3, 4, 5), (2e9, 4e9, 8e9), default_cpu_hz=8e9)
    assert list(claims) == ["fig5_trends", "fig6_trends", "fig5_order", "fig6_order"]
    alone = {
        "fig5_trends": trend_claims(records, "num_uavs", (1, 2, 3, 4, 5)),
        "fig6_trends": trend_claims(records, "uav_cpu_hz", (2e9, 4e9, 8e9)),
        "fig5_order": ordering_claims(records, "num_uavs", (1, 2, 3, 4, 5)),
        "fig6_order": ordering_claims(records, "uav_cpu_hz", (2e9, 4e9, 8e9), skip=(8e9,)),
    }
    assert {name: len(rows) for name, rows in claims.items()} == {
        name: len(rows) for name, rows in alone.items()
    }
    assert all("8 GHz" not in row["claim"] for row in claims["fig6_order"])
    family = [row for rows in claims.values() for row in rows]
    assert family == holm_verdicts([row for rows in alone.values() for row in rows])
    assert {row["family"] for row in family} == {len(family)}  # one correction over both sweeps


def test_overall_verdict_rules():
    def rows(*verdicts):
        return [{"verdict": v} for v in verdicts]

    assert overall_verdict(rows("a > b", "a > b")) == ("reproduced", "2: a > b 2")
    assert overall_verdict(rows("a > b", "a < b", "not yet measured"))[0] == "refuted"
    assert overall_verdict(rows("a > b", "not yet measured"))[0] == "not yet measured"
    assert overall_verdict(rows("a > b", "no difference shown"))[0] == "not reproduced"
    with pytest.raises(ValueError, match="at least one claim"):
        overall_verdict([])


def test_complete_points_needs_every_method_with_enough_seeds():
    records = _sweep_records(lambda m, u: 100.0)
    records = [
        r
        for r in records
        if not (r["method"] == "sb3-ppo" and r["scenario"] == {"num_uavs": 2} and r["seed"] == 4)
    ]
    points = [{"num_uavs": 1}, {"num_uavs": 2}, {}]
    assert complete_points(records, ("ckan-happo", "sb3-ppo"), points) == [{"num_uavs": 1}, {}]
    assert complete_points(records, ("ckan-happo", "sb3-ppo"), points, min_seeds=4) == points


def test_holm_verdicts_adjust_over_the_family_and_keep_the_sign():
    rows = [
        {"claim": "x", "metric": "processed_mbit_mean", "n": 5, "mean": 1.0, "p": 0.01},
        {"claim": "y", "metric": "processed_mbit_mean", "n": 5, "mean": -1.0, "p": 0.02},
        {"claim": "z", "metric": "processed_mbit_mean", "n": 5, "mean": 1.0, "p": 0.03},
        {"claim": "w", "metric": "processed_mbit_mean", "n": 1},
    ]
    out = holm_verdicts(rows)
    assert [r["verdict"] for r in out] == ["a > b", "a < b", "a > b", "not yet measured"]
    assert out[0]["p_holm"] == pytest.approx(0.03) and out[1]["p_holm"] == pytest.approx(0.04)
    assert out[2]["p_holm"] == pytest.approx(0.04)  # rejected alone at 0.03, still below 0.05 here

    rows[2]["p"] = 0.06
    out = holm_verdicts(rows)
    assert out[2]["verdict"] == "no difference shown" and out[2]["p_holm"] == pytest.approx(0.06)
    assert "p_holm" not in out[3]
    few = holm_verdicts(
        [
            {
                "claim": "v",
                "metric": "processed_mbit_mean",
                "n": 3,
                "mean": 2.0,
                "p": 1e-6,
                "low": 1.0,
                "high": 3.0,
                "wins": 3,
            }
        ]
    )
    assert few[0]["verdict"] == "not yet measured" and "3/3" in str(
        comparison_table(few)
    )  # fewer than 5 seeds


def test_comparison_table_prints_the_interval_and_the_wins():
    records = [_record("a", s, 10.0 + s + 0.1 * s * s) for s in range(5)] + [
        _record("b", s, 9.0 + s) for s in range(5)
    ]
    rows = holm_verdicts([paired_claim("A vs B", Arm("a"), Arm("b"), records)])
    text = str(comparison_table(rows))
    assert "A vs B" in text and "5/5" in text and "a > b" in text and "seeds > 0" in text
    family = holm_verdicts([paired_claim("A vs B", Arm("a"), Arm("b"), records)] * 3)
    assert (
        "over the 3 measured rows of the family" in comparison_table(family[:1]).notes[0]
    )  # a slice keeps its family
    assert f"+{rows[0]['mean']:.1f}" in text


def test_violation_type_table_reports_percent_per_agent_type():
    records = [_record("heuristic", s, 1.0, area=0.01 * s, data=0.002) for s in range(3)]
    table = violation_type_table(records, ("heuristic", "random"))
    assert len(table.rows) == 1
    row = table.rows[0]
    assert row[1] == "3" and row[3] == "0.20" and row[5] == "1.00"  # data 0.2%, area mean 1%


def test_relative_scores_aggregate_and_improvement():
    points = [{}, {"num_uavs": 2}]
    records = []
    for j, point in enumerate(points):
        records += [_record("heuristic", s, 100.0 * (j + 1), scenario=point) for s in range(4)]
        records += [_record("x", s, 110.0 * (j + 1) + s, scenario=point) for s in range(4)]
        records += [
            _record("y", s, 90.0 * (j + 1), scenario=point) for s in range(5)
        ]  # seed 4 not everywhere
    scores = relative_scores(records, ("x", "y"), points)
    assert scores["x"].shape == (4, 2)
    np.testing.assert_allclose(scores["x"][:, 0], [1.10, 1.11, 1.12, 1.13])
    np.testing.assert_allclose(scores["y"], 0.9)
    aggregate = aggregate_table(scores, reps=200)
    assert aggregate.rows[1][3] == "0.900"
    improvement = improvement_table(scores, [("x", "y")], reps=200)
    assert improvement.rows[0][1] == "1.00"
    with pytest.raises(ValueError, match="no seed is common"):
        relative_scores(records, ("x",), [{"num_uavs": 3}])
    with pytest.raises(ValueError, match="no sb3-ppo record"):
        relative_scores(records, ("x",), points, reference="sb3-ppo")


def test_optimality_table_divides_by_the_bound_and_the_oracles():
    records = [_record("ckan-happo", s, 800.0 + s) for s in range(2)]
    records.append(
        {
            "method": "upper-bound",
            "seed": 0,
            "scenario": {},
            "trainer": {},
            "bound": {"bound_mbit_episodes": [1600.0, 1600.0]},
        }
    )
    for s in range(2):
        found = {
            source: {
                rule: {"processed_mbit_mean": value}
                for rule, value in (("fixed", 1000.0), ("observed", 1100.0), ("full", 1250.0))
            }
            for source in ("heuristic", "ckan-happo")
        }
        records.append({"method": "oracles", "seed": s, "scenario": {}, "trainer": {}, "oracles": found})
    row = optimality_table(records, ("ckan-happo", "sb3-ppo")).rows[0]
    assert row[2] == "800.5" and row[3] == f"{100 * 800.5 / 1600:.1f}"
    assert row[4] == "80.0" and row[6] == f"{100 * 800.5 / 1250:.1f}"
    assert row[7] == f"{100 * np.mean([800 / 1250, 801 / 1250]):.1f}"
    with pytest.raises(ValueError, match="upper-bound"):
        optimality_table(records[:2], ("ckan-happo",))
    with pytest.raises(ValueError, match="one upper-bound record"):  # two bounds for one point
        optimality_table(records + [records[2]], ("ckan-happo",))


def test_claims_cover_both_metrics_and_the_validation_split():
    from mcs.reports.comparisons import ablation_pairs, claims

    records = []
    for s in range(3):
        plain = _record("ckan-happo", s, 100.0 + s)
        plain["validation"] = {"processed_mbit_mean": 90.0 + s, "objective_mbit_mean": 95.0 + s}
        ablated = dict(_record("ckan-happo", s, 99.0 + s + 0.1 * s), trainer={"critic": "shared"})
        ablated["validation"] = {"processed_mbit_mean": 91.0 + s, "objective_mbit_mean": 96.0 + s + 0.1 * s}
        records += [plain, ablated]
    pairs = ablation_pairs({"shared-critic": {"critic": "shared"}})
    test = claims(records, pairs)
    assert [r["metric"] for r in test] == ["processed_mbit_mean", "objective_mbit_mean"]
    assert test[0]["mean"] == pytest.approx(-0.9)
    validation = claims(records, pairs, split="validation")
    assert validation[0]["mean"] == pytest.approx(1.0) and validation[1]["mean"] == pytest.approx(1.1)
    with pytest.raises(ValueError, match="split must be one of"):
        claims(records, pairs, split="test")


def test_scenario_pairs_contrast_a_scenario_change_with_the_default_seed_by_seed():
    from mcs.reports.comparisons import claims, scenario_pairs

    compact = {"compact_state": True}
    records = [_record("mlp-happo", s, 100.0 * s + 5.0) for s in range(5)]
    records += [_record("mlp-happo", s, 100.0 * s + 3.0 + 0.1 * s, scenario=compact) for s in range(5)]
    records += [
        _record("mlp-happo", 9, 0.0, scenario={"compact_state": True, "num_uavs": 4})
    ]  # another point
    pairs = scenario_pairs(("mlp-happo",), compact, "compact state")
    assert [(text, a.scenario, b.scenario) for text, a, b in pairs] == [
        ("MLP-HAPPO: compact state vs default", compact, None)
    ]
    row = claims(records, pairs)[0]
    assert row["n"] == 5 and row["mean"] == pytest.approx(-1.8) and row["wins"] == 0


def test_network_claims_compare_per_user_and_pair_by_seed():
    from mcs.reports.comparisons import network_claims

    small, large = {"compact_state": True}, {"num_users": 100, "num_uavs": 20, "compact_state": True}
    points = {"K=20, U=5": small, "K=100, U=20": large}
    records = []
    for s in range(5):
        shared = 10.0 * s  # a seed effect that every method of the seed shares, cancelled by the pairing
        records += [
            _record("heuristic", s, 20 * 50.0 + shared, scenario=small),
            _record("heuristic", s, 100 * 48.0 + shared, scenario=large),
            _record("ckan-happo", s, 20 * 53.0 + shared + 0.1 * s, scenario=small),  # +3 per user
            _record("ckan-happo", s, 100 * 52.0 + shared + 0.1 * s, scenario=large),  # +4 per user
            _record("cnn-happo", s, 100 * 51.0 + shared + 0.2 * s, scenario=large),
        ]
    rows = network_claims(records, points, methods=("ckan-happo", "cnn-happo"))
    assert [r["kind"] for r in rows] == ["lead"] * 2 + ["growth"] * 2 + ["lead"] * 2 + ["growth"] * 2 + [
        "order"
    ] * 2
    by_claim = {(r["claim"], r["metric"]): r for r in rows}
    lead = by_claim["CKAN-HAPPO vs heuristic at K=100, U=20, per user", "processed_mbit_mean"]
    assert lead["n"] == 5 and lead["mean"] == pytest.approx(4.0 + 0.1 * 2 / 100) and lead["wins"] == 5
    growth = by_claim[
        "CKAN-HAPPO's lead over heuristic per user, K=100, U=20 minus K=20, U=5", "processed_mbit_mean"
    ]
    assert growth["mean"] == pytest.approx(1.0 + 0.2 * (1 / 100 - 1 / 20)) and growth["wins"] == 5
    order = by_claim["CKAN-HAPPO vs CNN-HAPPO at K=100, U=20, per user", "processed_mbit_mean"]
    assert order["mean"] == pytest.approx(1.0 - 0.2 / 100) and order["wins"] == 5
    assert (
        by_claim[
            "CNN-HAPPO's lead over heuristic per user, K=100, U=20 minus K=20, U=5", "processed_mbit_mean"
        ]["n"]
        == 0
    )  # no CNN-HAPPO run at the smaller network
    with pytest.raises(ValueError, match="points must name"):
        network_claims(records, {"K=20, U=5": small})


def test_bound_check_oracle_and_parameter_tables():
    from mcs.reports.comparisons import Arm, bound_check, oracle_table, parameter_table

    config = {"num_users": 20, "sensing_rate_bps": [1.0, 2.0]}
    records = []
    for s in range(2):
        for method, value in (("heuristic", 1000.0), ("ckan-happo", 1050.0 + s)):
            record = _record(method, s, value)
            record["config"] = config
            record["evaluation"]["processed_mbit_episodes"] = [value - 10.0, value + 10.0]
            record["policy"] = {"kind": "happo", "parameters": {"user": 3319, "uav": 55815}}
            records.append(record)
        found = {
            m: {
                rule: {"processed_mbit_mean": v}
                for rule, v in (("fixed", 1000.0), ("observed", 1100.0), ("full", 1300.0))
            }
            for m in ("heuristic", "ckan-happo")
        }
        records.append(
            {
                "method": "oracles",
                "seed": s,
                "scenario": {},
                "trainer": {},
                "config": config,
                "oracles": found,
            }
        )
    records.append(
        {
            "method": "upper-bound",
            "seed": 0,
            "scenario": {},
            "trainer": {},
            "config": config,
            "bound": {"bound_mbit_episodes": [1500.0, 1061.0]},
        }
    )
    check = bound_check(records)
    assert check == {
        "points": 1,
        "episodes": 8,
        "exceeded": 0,
        "largest_ratio": pytest.approx(1061.0 / 1061.0),
    }
    records[-1]["bound"]["bound_mbit_episodes"] = [1500.0, 1060.5]
    assert bound_check(records)["exceeded"] == 1
    rows = oracle_table(records).rows
    assert rows[0][:3] == ("heuristic", "2", "1000.0") and rows[0][5] == "1300.0" and rows[0][6] == "1.300"
    assert rows[1][2] == "1050.5"
    table = parameter_table(records, {"CKAN-HAPPO": Arm("ckan-happo"), "missing": Arm("mlp-happo")})
    assert table.rows == [("CKAN-HAPPO", "3,319", "55,815", "59,134")]


def test_metric_names_have_one_source():
    from mcs.reports import comparisons, plotting
    from mcs.reports.comparisons import metric_label

    assert comparisons.METRICS == {"processed_mbit_mean": "processed", "objective_mbit_mean": "objective"}
    assert list(plotting.METRIC_AXES) == list(comparisons.METRICS)
    assert plotting.METRIC_AXES["objective_mbit_mean"] == "the paper's objective per episode (Mbit)"
    assert (
        metric_label("processed_mbit_mean") == "processed (Mbit)"
        and metric_label("uav_reward") == "UAV reward"
    )


def test_sweep_arm_names_the_default_point_with_no_overrides():
    from mcs.reports.comparisons import sweep_arm

    assert sweep_arm("ckan-happo", "num_uavs", 2) == Arm("ckan-happo", scenario={"num_uavs": 2})
    assert sweep_arm("heuristic", "num_uavs", 5) == Arm("heuristic", scenario={})


def test_kept_claims_lists_what_holm_keeps_per_metric():
    rows = holm_verdicts(
        [
            {
                "claim": "x",
                "metric": "processed_mbit_mean",
                "n": 5,
                "mean": 2.5,
                "low": 1.0,
                "high": 4.0,
                "p": 0.001,
            },
            {
                "claim": "y",
                "metric": "processed_mbit_mean",
                "n": 5,
                "mean": 0.2,
                "low": -1.0,
                "high": 1.4,
                "p": 0.7,
            },
            {
                "claim": "x",
                "metric": "user_reward",
                "n": 5,
                "mean": -0.04,
                "low": -0.06,
                "high": -0.02,
                "p": 0.002,
            },
            {"claim": "z", "metric": "user_reward", "n": 2},
        ]
    )
    assert kept_claims(rows, digits=2).splitlines() == [
        "processed (Mbit): 1 of 2 measured claims kept",
        "  x: a > b, +2.50 [+1.00, +4.00]",
        "user reward: 1 of 1 measured claims kept",
        "  x: a < b, -0.04 [-0.06, -0.02]",
    ]
