"""Unit tests of the job expansion, the atomic writer and the statistics behind the figures."""

import json
import os

import numpy as np
import pytest
from scipy import stats

from mcs.analysis.stats import mean_ci95
from mcs.experiments import (
    BUDGETS,
    FIG5_NUM_UAVS,
    FIG6_UAV_CPU_HZ,
    METHODS,
    Job,
    all_jobs,
    figure_jobs,
    is_done,
    make_job,
    write_json_atomic,
)
from mcs.experiments.records import record_path
from mcs.reports.plotting import moving_average, point_stats, record_bars


def test_figure_jobs_count_and_shared_default_scenario():
    fig5 = figure_jobs("5", "paper")
    fig6 = figure_jobs("6", "paper")
    seeds = BUDGETS["paper"].point_seeds
    assert len(fig5) == len(FIG5_NUM_UAVS) * len(METHODS) * seeds
    assert len(fig6) == len(FIG6_UAV_CPU_HZ) * len(METHODS) * seeds
    # U = 5 in Fig. 5 and f_u = 8 GHz in Fig. 6 are the default scenario: the same jobs.
    default5 = {j.name for j in fig5 if not j.scenario}
    default6 = {j.name for j in fig6 if not j.scenario}
    assert default5 == default6 and len(default5) == len(METHODS) * seeds
    union = all_jobs(("3", "4", "5", "6"), "paper")
    assert len({j.name for j in union}) == len(union)
    curves = figure_jobs("3", "paper")
    assert len(union) == len(fig5) + len(fig6) - len(default5) + len(
        [j for j in curves if j.name not in default5]
    )


def test_job_validation_names_the_field():
    with pytest.raises(ValueError, match="Job.method"):
        make_job("dqn", 0, "paper")
    with pytest.raises(ValueError, match="Job.budget"):
        make_job("random", 0, "huge")
    with pytest.raises(ValueError, match="Job.seed"):
        make_job("random", -1, "paper")
    with pytest.raises(ValueError, match="num_uavs"):
        make_job("random", 0, "paper", num_uavs=0)
    with pytest.raises(ValueError, match="figure"):
        figure_jobs("7", "paper")


def test_job_names_are_unique_and_stable():
    a = make_job("heuristic", 1, "smoke", uav_cpu_hz=2e9)
    b = Job(method="heuristic", scenario=(("uav_cpu_hz", 2e9),), seed=1, budget="smoke")
    assert a.name == b.name
    assert "uav_cpu_hz=2GHz" in a.name
    assert a.name != make_job("heuristic", 1, "smoke", uav_cpu_hz=4e9).name


def _complete_record(job) -> dict:
    """A complete record for ``job``: the smoke random policy's, renamed (no training needed)."""
    from mcs.experiments import run_job

    record, _, policy = run_job(make_job("random", 0, "smoke"))
    return {
        **record,
        "job": job.name,
        "method": job.method,
        "seed": job.seed,
        "policy": {"kind": "random", "seed": policy.seed},
    }


def test_a_job_may_carry_a_budget_of_its_own_and_sb3_trainer_overrides():
    import dataclasses

    from mcs.experiments import Budget

    own = dataclasses.replace(BUDGETS["paper"], name="tuning", episodes=40)
    job = make_job("sb3-ppo", 0, own, trainer={"n_epochs": 5})
    assert job.spec == own and job.name.startswith("tuning__sb3-ppo__n_epochs=5__")
    assert job.to_dict()["budget"] == "tuning" and make_job("random", 0, "smoke").spec == BUDGETS["smoke"]
    assert isinstance(job.spec, Budget)
    with pytest.raises(ValueError, match="Job.budget"):
        make_job("random", 0, "tuning")  # a name must be one of BUDGETS
    with pytest.raises(ValueError, match="Job.budget"):
        make_job("random", 0, dataclasses.replace(own, name="paper"))  # and a Budget of its own another name


def test_run_job_scores_only_the_splits_asked_for():
    from mcs.experiments import run_job

    record, curves, _ = run_job(make_job("random", 0, "smoke"), splits=("validation",))
    assert "validation" in record and "evaluation" not in record and curves == {}
    assert record["seeds"]["test"] == [] and len(record["seeds"]["validation"]) == 1
    with pytest.raises(ValueError, match="splits"):
        run_job(make_job("random", 0, "smoke"), splits=("test",))


@pytest.mark.slow
@pytest.mark.parametrize("processes", [1, 2])
def test_run_all_keeps_the_order_of_its_items(processes):
    from mcs.experiments import run_all

    finished = []
    assert run_all(abs, [-3, 1, -2], processes, done=finished.append, fresh_workers=True) == [3, 1, 2]
    assert sorted(finished) == [1, 2, 3]
    with pytest.raises(ValueError, match="processes"):
        run_all(abs, [1], 0)


def test_atomic_write_and_is_done(tmp_path):
    job = make_job("random", 0, "smoke")
    path = record_path(tmp_path, job.name)
    assert not is_done(tmp_path, job)
    path.write_text('{"job": "' + job.name + '", "trunc')  # a torn file is not a result
    assert not is_done(tmp_path, job)
    write_json_atomic(path, {"job": job.name, "x": np.arange(3)})
    assert not is_done(tmp_path, job)  # parses, but is not a complete record
    write_json_atomic(path, {**_complete_record(job), "x": np.arange(3)})
    assert is_done(tmp_path, job)
    assert json.loads(path.read_text())["x"] == [0, 1, 2]
    assert [p for p in os.listdir(tmp_path) if p.endswith(".tmp")] == []


def test_atomic_write_gives_the_umask_mode_not_mkstemps(tmp_path):
    old = os.umask(0o022)
    try:
        write_json_atomic(tmp_path / "a.json", {"a": 1})
        os.umask(0o077)
        write_json_atomic(tmp_path / "b.json", {"b": 1})
    finally:
        os.umask(old)
    assert (tmp_path / "a.json").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "b.json").stat().st_mode & 0o777 == 0o600


def test_atomic_write_keeps_old_file_when_serialisation_fails(tmp_path):
    path = tmp_path / "r.json"
    write_json_atomic(path, {"a": 1})
    with pytest.raises(TypeError):
        write_json_atomic(path, {"a": object()})
    assert json.loads(path.read_text()) == {"a": 1}
    assert [p for p in os.listdir(tmp_path) if p != "r.json"] == []


def test_mean_ci95_matches_t_interval():
    x = np.array([1.0, 2.0, 4.0, 7.0])
    mean, half = mean_ci95(x)
    assert mean == pytest.approx(3.5)
    assert half == pytest.approx(stats.t.ppf(0.975, 3) * np.std(x, ddof=1) / 2.0)
    assert mean_ci95(np.array([5.0]))[1] == 0.0


def test_moving_average_by_hand():
    np.testing.assert_allclose(moving_average(np.array([1.0, 3.0, 5.0, 7.0]), 2), [1.0, 2.0, 4.0, 6.0])
    with pytest.raises(ValueError, match="window"):
        moving_average(np.ones(3), 0)


def _record(method, scenario, mbit, viol=0.0):
    return {
        "method": method,
        "scenario": scenario,
        "curves": {},
        "evaluation": {"processed_mbit_mean": mbit, "violation_rate": viol},
    }


def test_point_stats_groups_by_parameter_and_default():
    records = [
        _record("heuristic", {"num_uavs": 2}, 500.0),
        _record("heuristic", {"num_uavs": 2}, 520.0),
        _record("heuristic", {}, 900.0),
        _record("heuristic", {"uav_cpu_hz": 2e9}, 1.0),
    ]
    data = point_stats(records, "num_uavs", 5)
    xs, mean, half, counts = data["heuristic"]
    np.testing.assert_array_equal(xs, [2.0, 5.0])
    np.testing.assert_allclose(mean, [510.0, 900.0])
    assert counts == [2, 1]


def test_ablation_jobs_and_records_stay_out_of_the_figures():
    from mcs.experiments import ABLATIONS, CONTROL_METHODS, MIXED_METHODS

    jobs = figure_jobs("ablations", "paper")
    seeds = BUDGETS["paper"].point_seeds
    sources = {"ckan-happo", "heuristic"}  # the default-scenario jobs the mixed policies load
    assert len(jobs) == (len(ABLATIONS) + len(CONTROL_METHODS) + len(sources) + len(MIXED_METHODS)) * seeds
    assert all_jobs(("ablations",), "paper")[-2 * seeds :] == [j for j in jobs if j.method in MIXED_METHODS]
    assert len({j.name for j in jobs}) == len(jobs)
    shared = make_job("ckan-happo", 0, "paper", trainer={"critic": "shared"})
    assert "critic=shared" in shared.name and shared.name != make_job("ckan-happo", 0, "paper").name
    with pytest.raises(ValueError, match="Job.trainer"):
        make_job("heuristic", 0, "paper", trainer={"critic": "shared"})
    ablated = dict(_record("ckan-happo", {}, 5.0), trainer={"critic": "shared"})
    plain = _record("ckan-happo", {}, 900.0)
    xs, mean, _, _ = point_stats([ablated, plain], "num_uavs", 5)["ckan-happo"]
    assert list(mean) == [900.0]
    assert [bar[1] for bar in record_bars([dict(ablated, seed=0), dict(plain, seed=0)])] == [900.0]


def test_select_records_matches_overrides_exactly():
    from mcs.reports.plotting import select_records

    shared = dict(_record("ckan-happo", {}, 5.0), trainer={"critic": "shared"}, seed=1)
    plain1 = dict(_record("ckan-happo", {}, 900.0), trainer={}, seed=1)
    plain0 = dict(_record("ckan-happo", {}, 910.0), seed=0)  # no "trainer" key: the default trainer
    swept = dict(_record("ckan-happo", {"num_uavs": 2}, 500.0), seed=0)
    other = dict(_record("cnn-happo", {}, 950.0), seed=0)
    records = [shared, plain1, plain0, swept, other]
    assert select_records(records, "ckan-happo") == [plain0, plain1]  # sorted by seed
    assert select_records(records, "ckan-happo", trainer={"critic": "shared"}) == [shared]
    assert select_records(records, "ckan-happo", scenario={"num_uavs": 2}) == [swept]
    assert select_records(records, "ckan-happo", scenario={"num_uavs": 3}) == []
    separate = dict(
        _record("ckan-happo", {}, 800.0), trainer={"share_actor_types": []}, seed=0
    )  # as JSON stores ()
    assert select_records([separate], "ckan-happo", trainer={"share_actor_types": ()}) == [separate]


def test_evaluation_summary_mean_and_interval():
    from mcs.reports.plotting import evaluation_summary

    records = [dict(_record("random", {}, m, v), seed=s) for s, (m, v) in enumerate([(1.0, 0.1), (3.0, 0.3)])]
    out = evaluation_summary(records)
    assert out["n"] == 2 and out["seeds"] == [0, 1]
    # two samples 1 and 3: mean 2, s = sqrt(2), half-width t(0.975, 1) * sqrt(2) / sqrt(2) = 12.706
    assert out["processed_mbit_mean"][0] == pytest.approx(2.0)
    assert out["processed_mbit_mean"][1] == pytest.approx(stats.t.ppf(0.975, 1))
    assert out["violation_rate"][0] == pytest.approx(0.2)
    assert evaluation_summary([])["processed_mbit_mean"] is None


def test_contrast_ci95_welch_by_hand():
    from mcs.analysis.stats import contrast_ci95

    a, b = [1.0, 2.0, 3.0], [4.0, 6.0]  # var 1 (n 3) and var 2 (n 2)
    out = contrast_ci95([a, b], [1.0, -1.0])
    se2 = 1.0 / 3 + 2.0 / 2
    df = se2**2 / ((1.0 / 3) ** 2 / 2 + (2.0 / 2) ** 2 / 1)
    assert out["estimate"] == pytest.approx(2.0 - 5.0)
    assert out["df"] == pytest.approx(df)
    assert out["ci95"] == pytest.approx(stats.t.ppf(0.975, df) * np.sqrt(se2))
    assert out["n"] == [3, 2]
    # equal sizes and variances: Welch's df is 2(n - 1), the pooled two-sample t-interval
    eq = contrast_ci95([[0.0, 2.0, 4.0], [1.0, 3.0, 5.0]], [1.0, -1.0])
    assert eq["df"] == pytest.approx(4.0)
    assert eq["ci95"] == pytest.approx(stats.t.ppf(0.975, 4) * np.sqrt(4.0 / 3 + 4.0 / 3))
    # a second difference with weights (1, -2, 1)
    dd = contrast_ci95([[1.0, 1.0], [2.0, 2.0], [5.0, 5.0]], [1.0, -2.0, 1.0])
    assert dd["estimate"] == pytest.approx(2.0) and dd["ci95"] == 0.0
    with pytest.raises(ValueError, match="at least 2 samples"):
        contrast_ci95([[1.0], [2.0, 3.0]], [1.0, -1.0])
    with pytest.raises(ValueError, match="one weight per group"):
        contrast_ci95([[1.0, 2.0]], [1.0, -1.0])


def test_job_status_groups_done_and_missing(tmp_path):
    from mcs.experiments import load_results
    from mcs.reports.plotting import job_status

    jobs = figure_jobs("3", "smoke")
    done = [j for j in jobs if j.method == "ckan-happo" and j.seed == 0]
    for job in done:
        write_json_atomic(record_path(tmp_path, job.name), _complete_record(job))
    status = job_status(jobs, load_results(tmp_path))
    # the same verdict as is_done on the folder
    assert [j.seed for j in jobs if j.method == "ckan-happo" and is_done(tmp_path, j)] == status[0]["done"]
    assert [s["method"] for s in status] == ["ckan-happo", "cnn-happo", "mlp-happo"]
    assert status[0]["done"] == [0] and status[0]["missing"] == [1]
    assert status[1]["done"] == [] and status[1]["missing"] == [0, 1]
    assert status[0]["scenario"] == {} and status[0]["trainer"] == {}


def test_reproduce_methods_filter_runs_only_those_jobs(tmp_path):
    from mcs.experiments import load_results, reproduce

    ran = reproduce(("5",), budget="smoke", out_dir=tmp_path, progress=False, methods=("random",))
    expected = [j.name for j in figure_jobs("5", "smoke") if j.method == "random"]
    assert sorted(ran) == sorted(expected) and len(expected) == 2
    assert sorted(r["job"] for r in load_results(tmp_path)) == sorted(expected)
    # a second call finds them done
    assert reproduce(("5",), budget="smoke", out_dir=tmp_path, progress=False, methods=("random",)) == []
    for bad in ((), ("ppo",)):
        with pytest.raises(ValueError, match="methods"):
            reproduce(("5",), budget="smoke", out_dir=tmp_path, progress=False, methods=bad)


def test_compute_time_sums_wall_seconds_per_method():
    from mcs.experiments import compute_time

    records = [
        {"method": "random", "wall_s": 1.5},
        {"method": "ckan-happo", "wall_s": 100.0},
        {"method": "ckan-happo", "wall_s": 140.0},
    ]
    summary = compute_time(records, workers=2)
    assert list(summary["per_method"]) == ["ckan-happo", "random"]
    assert summary["per_method"]["ckan-happo"] == {"jobs": 2, "seconds": 240.0, "mean_s": 120.0}
    assert summary["jobs"] == 3 and summary["seconds"] == 241.5
    assert summary["hours_on_workers"] == pytest.approx(241.5 / 2 / 3600)
    with pytest.raises(ValueError, match="workers"):
        compute_time(records, workers=0)


def test_cost_by_part_counts_a_shared_job_in_its_first_part():
    from mcs.experiments import FIGURES, PARTS, cost_by_part

    default = make_job("ckan-happo", 0, "smoke")  # a curve run, and a point of Fig. 5 and Fig. 6
    swept = make_job("heuristic", 0, "smoke", num_uavs=2)
    records = [{"job": default.name, "wall_s": 30.0}, {"job": swept.name, "wall_s": 2.0}]
    parts = cost_by_part(records, "smoke")
    assert list(parts) == list(PARTS)
    assert parts["3"]["done"] == 1 and parts["3"]["seconds"] == 30.0
    assert parts["5"]["done"] == 1 and parts["5"]["seconds"] == 2.0 and parts["6"]["done"] == 0
    assert sum(part["planned"] for name, part in parts.items() if name != "large") == len(
        all_jobs(FIGURES, "smoke")
    )
    assert parts["large"]["planned"] == len(figure_jobs("large", "smoke"))  # its jobs are none of the list's


def test_a_job_that_reads_other_jobs_waits_for_them(tmp_path, capsys):
    from mcs.experiments import reproduce, sources

    mixed = make_job("ckan-users+heuristic-uavs", 0, "smoke")
    assert [j.method for j in sources(mixed)] == ["ckan-happo", "heuristic"]
    assert [j.method for j in sources(make_job("oracles", 1, "smoke"))] == [
        "heuristic",
        "ckan-happo",
        "cnn-happo",
        "mlp-happo",
    ]
    assert sources(make_job("heuristic", 0, "smoke")) == []
    ran = reproduce(("ablations",), budget="smoke", out_dir=tmp_path, methods=("ckan-users+heuristic-uavs",))
    assert ran == [] and not is_done(tmp_path, mixed)
    assert "1 job(s) wait for the results they read" in capsys.readouterr().out


def test_the_pipeline_runs_on_a_students_own_scenario(tmp_path):
    from mcs.experiments import all_jobs, load_results, reproduce, sweep_points

    base = {"area_x_m": 2000.0, "num_uavs": 3}
    jobs = all_jobs(("3", "5"), "smoke", base=base)
    assert all(dict(j.scenario)["area_x_m"] == 2000.0 for j in jobs)
    # the sweep of Fig. 5 sets its own number of UAVs; the curves keep the base's 3
    assert {dict(j.scenario).get("num_uavs", 5) for j in jobs if j.method == "random"} == {2, 5}
    assert {dict(j.scenario)["num_uavs"] for j in jobs if j.method == "ckan-happo" and j.seed == 1} == {
        3
    }  # Fig. 3 only
    assert sweep_points(BUDGETS["smoke"], "5", {"num_uavs": 5}) == [
        {"num_uavs": 2},
        {},
    ]  # the default: no overrides
    ran = reproduce(("5",), budget="smoke", out_dir=tmp_path, progress=False, methods=("random",), base=base)
    assert len(ran) == 2 and {r["config"]["area_x_m"] for r in load_results(tmp_path)} == {2000.0}
    with pytest.raises(ValueError, match="not ScenarioConfig fields"):
        all_jobs(("3",), "smoke", base={"gamma": 0.5})
