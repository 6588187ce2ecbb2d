"""The large network: its preset (five times the paper's network at the paper's UAVs per square metre),
its jobs (the figure key ``large``, never in the default list) and a smoke run of them."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from mcs.experiments import (
    BUDGETS,
    EXTRA_FIGURES,
    FIGURES,
    LARGE_METHODS,
    LARGE_NETWORKS,
    LARGE_STUDY_STATE,
    LEARNED_METHODS,
    all_jobs,
    figure_jobs,
    large_study_points,
    load_results,
    make_job,
    policy_committed,
    run_job,
)
from mcs.model.config import LARGE_NETWORK, ScenarioConfig, at_paper_density

REPO = Path(__file__).resolve().parent.parent


def _per_square_metre(cfg: ScenarioConfig, count: int) -> float:
    return count / (cfg.area_x_m * cfg.area_y_m)


def test_the_preset_keeps_the_papers_uavs_per_square_metre():
    paper, large = ScenarioConfig(), ScenarioConfig(**LARGE_NETWORK)
    assert (large.num_users, large.num_uavs) == (100, 20)
    assert large.area_x_m == large.area_y_m == 2000.0
    assert math.isclose(_per_square_metre(large, large.num_uavs), _per_square_metre(paper, paper.num_uavs))
    # what cannot stay the paper's at 5 users per UAV against its 4: the users per square metre
    assert math.isclose(
        _per_square_metre(large, large.num_users), 1.25 * _per_square_metre(paper, paper.num_users)
    )
    assert large.replace(**{k: getattr(paper, k) for k in LARGE_NETWORK}) == paper  # nothing else changes
    assert not large.implausible()


def test_the_users_density_rule_is_the_scale_benchmarks():
    users = ScenarioConfig(**at_paper_density(100, 20, keep="users"))
    assert math.isclose(_per_square_metre(users, 100), _per_square_metre(ScenarioConfig(), 20))
    assert (
        at_paper_density(20, 5)
        == at_paper_density(20, 5, keep="users")
        == {"num_users": 20, "num_uavs": 5, "area_x_m": 1000.0, "area_y_m": 1000.0}
    )
    for bad, match in (
        ({"num_users": 0, "num_uavs": 5}, "num_users"),
        ({"num_users": 20, "num_uavs": 2.0}, "num_uavs"),
        ({"num_users": 20, "num_uavs": 5, "keep": "agents"}, "keep"),
    ):
        with pytest.raises(ValueError, match=match):
            at_paper_density(**bad)


def test_the_large_figure_has_five_methods_at_both_networks_and_stays_out_of_the_default_list():
    assert "large" in EXTRA_FIGURES and "large" not in FIGURES
    assert (
        FIGURES == ("3", "4", "ablations", "5", "6", "optimality") and len(all_jobs(FIGURES, "paper")) == 355
    )
    points = large_study_points("paper")
    assert points == {
        "K=20, U=5": {"compact_state": True},
        "K=100, U=20": {**LARGE_NETWORK, "compact_state": True},
    }
    assert LARGE_STUDY_STATE == {"compact_state": True}
    jobs = figure_jobs("large", "paper")
    seeds = BUDGETS["paper"].point_seeds
    assert len(jobs) == len(points) * len(LARGE_METHODS) * seeds == 50
    quick_first = [m for m in LARGE_METHODS if m not in LEARNED_METHODS] + list(LEARNED_METHODS)
    assert [(dict(j.scenario), j.method, j.seed) for j in jobs] == [
        (point, m, s) for point in points.values() for m in quick_first for s in range(seeds)
    ]
    assert set(LARGE_METHODS) == {"ckan-happo", "cnn-happo", "mlp-happo", "heuristic", "random"}
    assert all(j.trainer == () for j in jobs)
    assert jobs[-1].name == (
        "paper__mlp-happo__area_x_m=2000.0-area_y_m=2000.0-compact_state=True-num_uavs=20-"
        f"num_users=100__{jobs[-1].name.split('__')[3]}__seed4"
    )
    assert not {j.name for j in jobs} & {j.name for j in all_jobs(FIGURES, "paper")}
    assert [j.method for j in all_jobs(("large",), "paper", methods=("heuristic",))] == [
        "heuristic"
    ] * 2 * seeds


def test_a_method_that_reads_no_state_is_the_same_with_the_compact_state():
    """The decisions page says the heuristic's and the random policy's runs do not change with it."""
    for method in ("heuristic", "random"):
        plain, compact = (
            run_job(make_job(method, 0, "smoke", **scenario))[0] for scenario in ({}, LARGE_STUDY_STATE)
        )
        assert compact["config"]["compact_state"] and not plain["config"]["compact_state"]
        assert compact["evaluation"] == plain["evaluation"] and compact["validation"] == plain["validation"]


def test_the_smoke_budgets_large_network_is_small_with_five_users_per_uav():
    jobs = figure_jobs("large", "smoke")
    assert len(jobs) == 2 * len(LARGE_METHODS) and {j.seed for j in jobs} == {0}
    cfg = ScenarioConfig(**LARGE_NETWORKS["smoke"])
    assert (cfg.num_users, cfg.num_uavs) == (30, 6)
    assert math.isclose(_per_square_metre(cfg, cfg.num_uavs), _per_square_metre(ScenarioConfig(), 5))


@pytest.mark.slow
def test_reproduce_runs_the_large_figure_only_when_named(tmp_path):
    command = [
        sys.executable,
        "-m",
        "mcs",
        "reproduce",
        "--budget",
        "smoke",
        "--figure",
        "large",
        "--jobs",
        "1",
        "--no-progress",
        "--out",
        str(tmp_path),
    ]
    done = subprocess.run(command, cwd=REPO, capture_output=True, text=True, check=True)
    assert "10 job(s) run, 0 already done, 0 still to run" in done.stdout
    records = load_results(tmp_path)
    assert sorted(r["job"] for r in records) == sorted(j.name for j in figure_jobs("large", "smoke"))
    assert sorted(r["config"]["num_users"] for r in records) == [20] * 5 + [30] * 5
    assert all(
        r["config"]["compact_state"] and r["config"]["area_x_m"] == r["config"]["area_y_m"] for r in records
    )


def test_the_critics_take_most_of_the_update_at_the_large_network():
    """Chapter 10 says so of every learned method, from the committed benchmark."""
    from mcs.experiments import LEARNED_METHODS, load_report
    from mcs.model.layout import ObsLayout

    rows = load_report("bench_large.json")["rows"]
    large = [row for row in rows if row["scenario"] == "large"]
    assert {row["method"] for row in large} == set(LEARNED_METHODS)
    assert all(row["critic_s"] > 0.5 * row["update_s"] for row in large)
    K, U = LARGE_NETWORK["num_users"], LARGE_NETWORK["num_uavs"]
    # every user's observation (5 + 3U) and every UAV's (3U + 1 + 3K), and the time: 6 K U and more
    assert {row["state_dim"] for row in large} == {
        ObsLayout.from_config(ScenarioConfig(**LARGE_NETWORK)).state_dim
    }
    assert large[0]["state_dim"] == K * (5 + 3 * U) + U * (3 * U + 1 + 3 * K) + 1 == 13_721
    paper = {row["method"]: row["iteration_s"] for row in rows if row["scenario"] == "paper"}
    ratios = sorted(row["iteration_s"] / paper[row["method"]] for row in large)
    assert (round(ratios[0]), round(ratios[-1])) == (36, 53)  # "36 to 53 times the paper's"


def test_what_the_compact_state_saves_at_the_large_network_is_the_committed_benchmark():
    """Chapter 10 and the decisions page: the critics' share with the paper's state, and the saving."""
    from mcs.experiments import LEARNED_METHODS, load_report

    rows = {(row["method"], row["scenario"]): row for row in load_report("bench_large.json")["rows"]}
    share = sorted(
        round(100 * rows[m, "large"]["critic_s"] / rows[m, "large"]["update_s"]) for m in LEARNED_METHODS
    )
    saving = [
        round(rows[m, "large"]["iteration_s"] / rows[m, "large-compact"]["iteration_s"])
        for m in LEARNED_METHODS
    ]
    assert (share[0], share[-1]) == (65, 86) and saving == [3, 3, 8]
    chapter = " ".join(
        "".join(c["source"])
        for c in json.loads((REPO / "notebooks" / "10_uavs_and_cpu_frequency.ipynb").read_text())["cells"]
    ).split()
    assert "a learned job would take 3 (CKAN-HAPPO, CNN-HAPPO) to 8 (MLP-HAPPO) times as long" in " ".join(
        chapter
    )
    decisions = " ".join((REPO / "book" / "decisions.md").read_text().split())
    assert (
        "critics take 65 to 86% of a learned method's update at the large network, and one learned job costs "
        "3 (CKAN-HAPPO, CNN-HAPPO) to 8 (MLP-HAPPO) times as much"
    ) in decisions


def test_only_the_learned_policies_of_the_large_network_stay_out_of_the_repository():
    jobs = figure_jobs("large", "paper")
    left_out = [j for j in jobs if not policy_committed(j)]
    large = large_study_points("paper")["K=100, U=20"]
    assert sorted((j.method, j.seed) for j in left_out) == sorted(
        (m, s) for m in LEARNED_METHODS for s in range(5)
    )
    assert all(dict(j.scenario) == large for j in left_out)
    assert all(policy_committed(j) for j in all_jobs(FIGURES, "paper"))


def test_a_large_network_record_without_its_policy_loads_and_says_how_to_get_it(tmp_path):
    from mcs.experiments.records import load_record_policy, write_record

    small, large = large_study_points("smoke").values()
    for scenario in (small, large):
        record = json.loads(
            write_record(tmp_path, *run_job(make_job("mlp-happo", 0, "smoke", **scenario))).read_text()
        )
        (tmp_path / record["policy"]["file"]).unlink()
        if scenario == large:
            [loaded] = load_results(tmp_path)
            assert loaded["job"] == record["job"]
            with pytest.raises(FileNotFoundError, match="--figure large --method mlp-happo --out DIR"):
                load_record_policy(loaded, tmp_path)
        else:
            with pytest.raises(ValueError, match="policy.pt it names is missing"):
                load_results(tmp_path)
            (tmp_path / f"{record['job']}.json").unlink()
