"""End to end: ``python -m mcs reproduce --budget smoke``, killed with SIGKILL and resumed."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from torch.backends.cpu import get_cpu_capability as torch_cpu_capability

from mcs.core.kernels import REEVALUATION_RTOL, kernel_info, prediction_interval
from mcs.core.machine import forced_environment
from mcs.core.seeds import TEST_SEEDS, TRAINING_SEEDS, VALIDATION_SEEDS
from mcs.experiments import (
    ANALYSIS_METHODS,
    BUDGETS,
    FIGURES,
    METHODS,
    MIXED_METHODS,
    ORACLE_SOURCES,
    all_jobs,
    load_results,
    reevaluation_check,
    seed_means,
)
from mcs.experiments.records import record_path
from mcs.reports.comparisons import violation_type_table
from mcs.reports.plotting import plot_processed_vs, plot_reward_curves

REPO = Path(__file__).resolve().parent.parent
REQUIRED_KEYS = {
    "commit",
    "config",
    "seed",
    "seeds",
    "budget",
    "method",
    "wall_s",
    "machine",
    "policy",
    "validation",
    "evaluation",
}


def _command(out: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "mcs",
        "reproduce",
        "--budget",
        "smoke",
        "--figure",
        "all",
        "--jobs",
        "2",
        "--out",
        str(out),
    ]


@pytest.fixture(scope="module")
def smoke_results(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    env = dict(os.environ, PYTHONHASHSEED="0")
    jobs = all_jobs(FIGURES, "smoke")
    # First run: killed (SIGKILL, the whole process group) as soon as a few result files exist.
    first = subprocess.Popen(
        _command(out),
        cwd=REPO,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.monotonic() + 240
    while not list(out.glob("*.json")) and time.monotonic() < deadline and first.poll() is None:
        time.sleep(0.02)
    try:
        os.killpg(first.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    first.wait()
    before = {p.name: p.read_bytes() for p in out.glob("*.json")}
    # a file being written when SIGKILL struck stays behind as its hidden temporary (never under its name)
    killed_temporaries = {p.name for p in out.iterdir() if p.suffix == ".tmp"}
    assert 1 <= len(before) < len(jobs), "the first run should have been interrupted part-way"
    # Second run: finishes the rest and leaves the finished files alone.
    second = subprocess.run(_command(out), cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert second.returncode == 0, second.stderr[-2000:]
    assert (
        f"{len(jobs) - len(before)} job(s) run, {len(before)} already done, 0 still to run" in second.stdout
    )
    return out, jobs, before, killed_temporaries


def test_interrupted_run_resumes_and_loses_nothing(smoke_results):
    out, jobs, before, killed = smoke_results
    for name, content in before.items():
        assert (out / name).read_bytes() == content, f"{name} was rewritten"
    for job in jobs:
        record = json.loads(record_path(out, job.name).read_text())
        if job.method in ANALYSIS_METHODS:
            assert {"bound" if job.method == "upper-bound" else "oracles"} <= set(record), job.name
            assert not {"policy", "evaluation"} & set(record), job.name
        else:
            assert REQUIRED_KEYS <= set(record), job.name
        assert record["job"] == job.name and record["budget"] == "smoke" and record["seed"] == job.seed
        assert record["machine"]["cores"] >= 1 and record["commit"]
        assert record["machine"]["kernels"].keys() == kernel_info().keys()  # what decided its kernels
        assert record["machine"]["kernels"]["torch_cpu_capability"] == torch_cpu_capability()
        assert record["cpu_s"] > 0
    assert {p.name for p in out.iterdir() if p.suffix == ".tmp"} <= killed  # the second run left none


def test_records_hold_curves_and_evaluations(smoke_results):
    out, jobs, _, _ = smoke_results
    records = load_results(out, budget="smoke")
    assert len(records) == len(jobs)
    for record in records:
        if record["method"] in ANALYSIS_METHODS:
            continue
        evaluation = record["evaluation"]
        assert evaluation["processed_mbit_mean"] > 0
        assert 0.0 <= evaluation["violation_rate"] <= 1.0
        if record["method"].endswith("happo"):
            assert len(record["curves"]["processed_mbit"]) == 16  # the smoke budget's episodes
        else:
            assert record["curves"] == {} and "curves_file" not in record


def test_records_name_disjoint_seeds_and_share_test_episodes(smoke_results):
    out, _, _, _ = smoke_results
    records = load_results(out, budget="smoke")
    tuning = set()
    test_by_point: dict = {}
    for record in records:
        seeds = record["seeds"]
        assert all(s in TRAINING_SEEDS for s in seeds["training"]), record["job"]
        assert (seeds["validation"] or record["method"] == "upper-bound") and all(
            s in VALIDATION_SEEDS for s in seeds["validation"]
        ), record["job"]
        assert seeds["test"] and all(s in TEST_SEEDS for s in seeds["test"]), record["job"]
        tuning |= set(seeds["validation"]) | set(seeds.get("search", []))
        test_by_point.setdefault(json.dumps(record["config"], sort_keys=True), set()).add(
            tuple(seeds["test"])
        )
    test = {s for r in records for s in r["seeds"]["test"]}
    assert not tuning & test
    # common random numbers: one set of test episodes per scenario point, whatever the method and seed
    assert all(len(sets) == 1 for sets in test_by_point.values())
    assert {r["method"] for r in records if r["method"] == "heuristic" and r["seeds"]["search"]}


def test_every_stored_policy_reevaluates_to_its_record_exactly(smoke_results):
    """Made and evaluated again on the same kernels: bitwise, whatever the CPU."""
    out, _, _, _ = smoke_results
    records = [
        r
        for r in load_results(out, budget="smoke")
        if not r["scenario"] and r["seed"] == 0 and r["method"] not in ANALYSIS_METHODS
    ]
    kinds = set()
    for record in records:
        kinds.add(record["policy"]["kind"])
        comparison = reevaluation_check(record, out)
        assert (comparison.kind, comparison.agrees) == ("bitwise", True), (
            record["job"],
            comparison.statement,
        )
    assert kinds == {"happo", "sb3", "heuristic", "random", "mixed"}


def test_the_mixed_policies_take_users_and_uavs_from_their_sources(smoke_results):
    out, _, _, _ = smoke_results
    by_job = {r["job"]: r for r in load_results(out, budget="smoke")}
    mixed = [r for r in by_job.values() if r["method"] in MIXED_METHODS]
    assert len(mixed) == len(MIXED_METHODS) * BUDGETS["smoke"].point_seeds
    for record in mixed:
        users, uavs = MIXED_METHODS[record["method"]]
        assert by_job[record["policy"]["users"]]["method"] == users
        assert by_job[record["policy"]["uavs"]]["method"] == uavs
        assert by_job[record["policy"]["users"]]["seed"] == record["seed"]
        # mixing changes the outcome: neither source's number
        sources = {
            by_job[record["policy"][role]]["evaluation"]["processed_mbit_mean"] for role in ("users", "uavs")
        }
        assert record["evaluation"]["processed_mbit_mean"] not in sources


def test_figures_draw_from_the_smoke_results(smoke_results):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out, _, _, _ = smoke_results
    records = load_results(out, budget="smoke")
    fig, axes = plt.subplots(1, 4)
    curves = plot_reward_curves(axes[0], records, "user_reward", window=4)
    assert set(curves) == {"ckan-happo", "cnn-happo", "mlp-happo"} and all(c[3] == 2 for c in curves.values())
    plot_reward_curves(axes[1], records, "uav_reward", window=4)
    fig5 = plot_processed_vs(axes[2], records, "num_uavs", 5)
    assert all(list(v[0]) == [2.0, 5.0] for v in fig5.values()) and len(fig5) == 6
    fig6 = plot_processed_vs(axes[3], records, "uav_cpu_hz", 8e9, xscale=1e-9)
    assert all(list(v[0]) == [4e9, 8e9] for v in fig6.values())
    plt.close(fig)
    assert len(violation_type_table(records, METHODS).rows) == 6  # every method at the default scenario


@pytest.mark.parametrize("method, seed", [("ckan-happo", 1), ("mlp-happo", 0)])
def test_a_record_rerun_from_its_fields_is_bitwise_identical(smoke_results, tmp_path, capsys, method, seed):
    from mcs.__main__ import main

    out, _, _, _ = smoke_results
    record = next(
        r
        for r in load_results(out, budget="smoke")
        if r["method"] == method and not r["scenario"] and not r["trainer"] and r["seed"] == seed
    )
    report_path = tmp_path / "rerun.json"
    assert main(["rerun", str(record_path(out, record["job"])), "--out", str(report_path)]) == 0
    report = json.loads(report_path.read_text())
    assert report["job"] == record["job"] and report["difference_mbit"] == 0.0
    assert report["within_noise"] and report["identical_evaluation"] and report["identical_curves"]
    assert report["comparison"] == {"kind": "bitwise", "agrees": True, "statement": "bitwise identical"}
    assert report["reevaluation"] == report["comparison"]  # the stored policy, evaluated again
    assert report["original"]["processed_mbit_mean"] == record["evaluation"]["processed_mbit_mean"]
    printed = capsys.readouterr().out
    assert "retrained: difference +0.000 Mbit, bitwise identical" in printed
    assert "stored policy evaluated again: bitwise identical" in printed


def test_a_rerun_on_other_kernels_is_held_to_the_seed_spread_and_the_tolerance(smoke_results, tmp_path):
    """The same record rerun in a process forced to another kernel level than the one that made it: the
    retraining is judged against the spread over the job's seeds, the re-evaluation within the tolerance,
    and both say which kernels differ."""
    out, _, _, _ = smoke_results
    record = next(
        r
        for r in load_results(out, budget="smoke")
        if r["method"] == "ckan-happo" and not r["scenario"] and not r["trainer"] and r["seed"] == 1
    )
    made = record["machine"]["kernels"]["torch_cpu_capability"]
    level = "avx2" if made == "DEFAULT" else "default"  # a level below this CPU's, other than the record's
    env = forced_environment(level)
    report_path = tmp_path / "rerun.json"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "mcs",
            "rerun",
            str(record_path(out, record["job"])),
            "--out",
            str(report_path),
        ],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout + done.stderr[-2000:]
    report = json.loads(report_path.read_text())
    other = f"another CPU capability ({level.upper()} here, {made} in the record)"
    assert report["comparison"]["kind"] == "seed spread" and report["comparison"]["agrees"]
    low, high = prediction_interval(seed_means(record_path(out, record["job"])))
    assert low <= report["rerun"]["processed_mbit_mean"] <= high
    assert (
        other in report["comparison"]["statement"]
        and "the job's 2 seeds" in report["comparison"]["statement"]
    )
    assert report["reevaluation"]["kind"] == "tolerance" and report["reevaluation"]["agrees"]
    assert report["reevaluation"]["statement"].startswith(f"within {REEVALUATION_RTOL:g} of the record")
    assert other in report["reevaluation"]["statement"] and other in done.stdout


def test_rerun_refuses_a_record_that_does_not_make_its_job_and_a_missing_file(smoke_results, tmp_path):
    from mcs.__main__ import main
    from mcs.experiments import job_from_record

    out, _, _, _ = smoke_results
    record = next(r for r in load_results(out, budget="smoke") if r["method"] == "mlp-happo")
    assert job_from_record(record).name == record["job"]
    with pytest.raises(ValueError, match="names job"):  # a record whose fields make another job's name
        job_from_record({**record, "seed": record["seed"] + 7})
    assert main(["rerun", str(tmp_path / "missing.json")]) == 2


def test_no_method_exceeds_the_upper_bound_on_any_test_episode(smoke_results):
    out, _, _, _ = smoke_results
    records = load_results(out, budget="smoke")
    bounds = {json.dumps(r["config"], sort_keys=True): r for r in records if r["method"] == "upper-bound"}
    assert len(bounds) == 3  # the smoke budget's default point, two UAVs, 4 GHz
    checked = 0
    for record in records:
        if record["method"] in ANALYSIS_METHODS:
            continue
        bound = bounds[json.dumps(record["config"], sort_keys=True)]  # every point has its bound
        assert bound["seeds"]["test"] == record["seeds"]["test"]
        assert all(
            p <= b
            for p, b in zip(
                record["evaluation"]["processed_mbit_episodes"],
                bound["bound"]["bound_mbit_episodes"],
                strict=True,
            )
        ), record["job"]
        checked += 1
    assert checked == sum(r["method"] not in ANALYSIS_METHODS for r in records)


def test_the_oracles_rank_their_rules_on_every_source(smoke_results):
    out, _, _, _ = smoke_results
    records = load_results(out, budget="smoke")
    (oracle,) = [r for r in records if r["method"] == "oracles"]
    (bound,) = [r for r in records if r["method"] == "upper-bound" and not r["scenario"]]
    assert set(oracle["oracles"]) == set(ORACLE_SOURCES)
    for found in oracle["oracles"].values():
        fixed, full = found["fixed"]["processed_mbit_episodes"], found["full"]["processed_mbit_episodes"]
        assert all(f >= x for f, x in zip(full, fixed, strict=True))
        assert all(f <= b for f, b in zip(full, bound["bound"]["bound_mbit_episodes"], strict=True))
