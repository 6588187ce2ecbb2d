"""mcs.comparisons on synthetic records: pairing by seed, Holm's verdicts, the tables' numbers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from mcs.comparisons import (
    Arm,
    aggregate_table,
    comparison_table,
    holm_verdicts,
    improvement_table,
    optimality_table,
    paired_claim,
    relative_scores,
    violation_type_table,
)


def _record(method, seed, processed, objective=None, scenario=None, **violations):
    evaluation = {"processed_mbit_mean": processed,
                  "objective_mbit_mean": processed + 10.0 if objective is None else objective}
    for name in ("user_energy", "data", "uav_energy", "area", "separation"):
        evaluation[f"violation_rate_{name}"] = violations.get(name, 0.0)
    return {"method": method, "seed": seed, "scenario": scenario or {}, "trainer": {}, "evaluation": evaluation}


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


def test_holm_verdicts_adjust_over_the_family_and_keep_the_sign():
    rows = [{"claim": "x", "metric": "processed_mbit_mean", "n": 5, "mean": 1.0, "p": 0.01},
            {"claim": "y", "metric": "processed_mbit_mean", "n": 5, "mean": -1.0, "p": 0.02},
            {"claim": "z", "metric": "processed_mbit_mean", "n": 5, "mean": 1.0, "p": 0.03},
            {"claim": "w", "metric": "processed_mbit_mean", "n": 1}]
    out = holm_verdicts(rows)
    assert [r["verdict"] for r in out] == ["a > b", "a < b", "a > b", "not yet measured"]
    assert out[0]["p_holm"] == pytest.approx(0.03) and out[1]["p_holm"] == pytest.approx(0.04)
    assert out[2]["p_holm"] == pytest.approx(0.04)  # rejected alone at 0.03, still below 0.05 here

    rows[2]["p"] = 0.06
    out = holm_verdicts(rows)
    assert out[2]["verdict"] == "no difference shown" and out[2]["p_holm"] == pytest.approx(0.06)
    assert "p_holm" not in out[3]
    few = holm_verdicts([{"claim": "v", "metric": "processed_mbit_mean", "n": 3, "mean": 2.0, "p": 1e-6,
                          "low": 1.0, "high": 3.0, "wins": 3}])
    assert few[0]["verdict"] == "not yet measured" and "3/3" in str(comparison_table(few))  # fewer than 5 seeds


def test_comparison_table_prints_the_interval_and_the_wins():
    records = [_record("a", s, 10.0 + s + 0.1 * s * s) for s in range(5)] + [_record("b", s, 9.0 + s) for s in range(5)]
    rows = holm_verdicts([paired_claim("A vs B", Arm("a"), Arm("b"), records)])
    text = str(comparison_table(rows))
    assert "A vs B" in text and "5/5" in text and "a > b" in text
    family = holm_verdicts([paired_claim("A vs B", Arm("a"), Arm("b"), records)] * 3)
    assert "over the 3 measured rows of the family" in comparison_table(family[:1]).notes[0]  # a slice keeps its family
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
        records += [_record("y", s, 90.0 * (j + 1), scenario=point) for s in range(5)]  # seed 4 not everywhere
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
    records.append({"method": "upper-bound", "seed": 0, "scenario": {}, "trainer": {},
                    "bound": {"bound_mbit_episodes": [1600.0, 1600.0]}})
    for s in range(2):
        found = {source: {rule: {"processed_mbit_mean": value} for rule, value in
                          (("fixed", 1000.0), ("observed", 1100.0), ("full", 1250.0))}
                 for source in ("heuristic", "ckan-happo")}
        records.append({"method": "oracles", "seed": s, "scenario": {}, "trainer": {}, "oracles": found})
    row = optimality_table(records, ("ckan-happo", "sb3-ppo")).rows[0]
    assert row[2] == "800.5" and row[3] == f"{100 * 800.5 / 1600:.1f}"
    assert row[4] == "80.0" and row[6] == f"{100 * 800.5 / 1250:.1f}"
    assert row[7] == f"{100 * np.mean([800 / 1250, 801 / 1250]):.1f}"
    with pytest.raises(ValueError, match="upper-bound"):
        optimality_table(records[:2], ("ckan-happo",))


def test_claims_cover_both_metrics_and_the_validation_split():
    from mcs.comparisons import ablation_pairs, claims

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


def test_bound_check_oracle_and_parameter_tables():
    from mcs.comparisons import Arm, bound_check, oracle_table, parameter_table

    config = {"num_users": 20, "sensing_rate_bps": [1.0, 2.0]}
    records = []
    for s in range(2):
        for method, value in (("heuristic", 1000.0), ("ckan-happo", 1050.0 + s)):
            record = _record(method, s, value)
            record["config"] = config
            record["evaluation"]["processed_mbit_episodes"] = [value - 10.0, value + 10.0]
            record["policy"] = {"kind": "happo", "parameters": {"user": 3319, "uav": 55815}}
            records.append(record)
        found = {m: {rule: {"processed_mbit_mean": v} for rule, v in (("fixed", 1000.0), ("observed", 1100.0),
                                                                     ("full", 1300.0))}
                 for m in ("heuristic", "ckan-happo")}
        records.append({"method": "oracles", "seed": s, "scenario": {}, "trainer": {}, "config": config,
                        "oracles": found})
    records.append({"method": "upper-bound", "seed": 0, "scenario": {}, "trainer": {}, "config": config,
                    "bound": {"bound_mbit_episodes": [1500.0, 1061.0]}})
    check = bound_check(records)
    assert check == {"points": 1, "episodes": 8, "exceeded": 0, "largest_ratio": pytest.approx(1061.0 / 1061.0)}
    records[-1]["bound"]["bound_mbit_episodes"] = [1500.0, 1060.5]
    assert bound_check(records)["exceeded"] == 1
    rows = oracle_table(records).rows
    assert rows[0][:3] == ("heuristic", "2", "1000.0") and rows[0][5] == "1300.0" and rows[0][6] == "1.300"
    assert rows[1][2] == "1050.5"
    table = parameter_table(records, {"CKAN-HAPPO": Arm("ckan-happo"), "missing": Arm("mlp-happo")})
    assert table.rows == [("CKAN-HAPPO", "3,319", "55,815", "59,134")]
