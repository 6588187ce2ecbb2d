"""The numbers of ``book/reproducibility.md`` against the committed files they come from.

The page is plain text, not executed, so this test recomputes what it states: the table of what the
committed records cost (``mcs.experiments.compute_time`` over every ``paper``-budget record under
``book/results/runs/``) and how many of the default list's planned jobs they are, the rerun check under
``book/results/checks/`` and the SB3 environment benchmark (``book/results/bench_sb3.json``), and
requires the page to print exactly those numbers. A new or changed record fails the test until the
page is updated (:func:`expected_numbers` gives every number the page must print).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mcs.core.kernels import REEVALUATION_RTOL
from mcs.core.machine import FORCED_ENVIRONMENTS
from mcs.experiments import (
    DEFAULT_RESULTS_DIR,
    EXTRA_FIGURES,
    FIGURES,
    PARTS,
    RUNS_DIR,
    all_jobs,
    compute_time,
    cost_by_part,
    load_results,
)
from mcs.experiments.cli import rerun_lines
from mcs.experiments.methods import METHODS as REGISTERED

PAGE = Path(__file__).resolve().parent.parent / "book" / "reproducibility.md"
CHECKS = DEFAULT_RESULTS_DIR / "checks"
RERUN_JOB = "paper__mlp-happo__default__f9065f__seed0"
RERUN_OTHER_FILE = f"rerun_{RERUN_JOB}.avx2.json"  # the same job rerun on other kernels
LABELS = {
    **{name: method.label for name, method in REGISTERED.items()},
    "sb3-ppo": "SB3 PPO",
    "ckan-users+heuristic-uavs": "CKAN users + heuristic UAVs",
    "heuristic-users+ckan-uavs": "heuristic users + CKAN UAVs",
    "upper-bound": "upper bound",
    "oracles": "oracles",
}


@pytest.fixture(scope="module")
def page() -> str:
    return PAGE.read_text()


@pytest.fixture(scope="module")
def flat(page) -> str:
    """The page with every run of white space (line breaks included) as one space."""
    return " ".join(page.split())


@pytest.fixture(scope="module")
def records() -> list[dict]:
    return load_results(RUNS_DIR, budget="paper")


def cost_table(records: list[dict]) -> str:
    """The markdown table that the page must contain."""
    cost = compute_time(records, workers=2)
    lines = ["| method | jobs | CPU-hours | mean seconds per job |", "|---|---|---|---|"]
    for method, row in cost["per_method"].items():
        lines.append(
            f"| {LABELS[method]} | {row['jobs']} | {row['seconds'] / 3600:.2f} | {row['mean_s']:.0f} |"
        )
    lines.append(f"| all | {cost['jobs']} | {cost['seconds'] / 3600:.2f} | |")
    return "\n".join(lines)


def part_table(records: list[dict]) -> str:
    """The markdown table of the parts of the job list that the page must contain."""
    lines = [
        "| part | jobs planned | jobs committed | CPU-hours | hours on 2 cores |",
        "|---|---|---|---|---|",
    ]
    for figure, part in cost_by_part(records).items():
        lines.append(
            f"| {PARTS[figure]} | {part['planned']} | {part['done']} | {part['seconds'] / 3600:.2f} | "
            f"{part['seconds'] / 2 / 3600:.2f} |"
        )
    return "\n".join(lines)


def scale_numbers() -> dict[str, str]:
    """The numbers of the page's paragraph on the cost's growth, from ``bench_scale.json``."""
    rows = json.loads((DEFAULT_RESULTS_DIR / "bench_scale.json").read_text())["rows"]
    base = next(r for r in rows if (r["users"], r["uavs"]) == (20, 5))
    top = next(r for r in rows if (r["users"], r["uavs"]) == (200, 20))
    return {
        "SCALE_BASE_S": f"{base['iteration_s']:.2f}",
        "SCALE_AGENTS": f"{top['agents'] / base['agents']:.1f}",
        "SCALE_TOP_RATIO": f"{top['iteration_s'] / base['iteration_s']:.0f}",
        "SCALE_TOP_UPDATE_SHARE": f"{100 * top['update_s'] / top['iteration_s']:.0f}",
        "SCALE_ENV_RATIO": f"{base['env_steps_per_s'] / top['env_steps_per_s']:.1f}",
    }


def critic_numbers() -> dict[str, str]:
    """The critics' part of CKAN-HAPPO's update and their size at both networks, from ``bench_large.json``."""
    rows = {
        row["scenario"]: row
        for row in json.loads((DEFAULT_RESULTS_DIR / "bench_large.json").read_text())["rows"]
        if row["method"] == "ckan-happo"
    }
    compact = rows["large-compact"]
    return {
        "COMPACT_STATE": str(compact["state_dim"]),
        "COMPACT_PARAMETERS": f"{compact['critic_parameters'] / 1e6:.2f}",
        "LARGE_S": f"{rows['large']['iteration_s']:.1f}",
        "COMPACT_S": f"{compact['iteration_s']:.1f}",
        "COMPACT_RATIO": f"{rows['large']['iteration_s'] / compact['iteration_s']:.1f}",
        "CRITIC_SHARE_PAPER": f"{100 * rows['paper']['critic_s'] / rows['paper']['update_s']:.0f}",
        "CRITIC_SHARE_LARGE": f"{100 * rows['large']['critic_s'] / rows['large']['update_s']:.0f}",
        "STATE_PAPER": f"{rows['paper']['state_dim']:,}",
        "STATE_LARGE": f"{rows['large']['state_dim']:,}",
        "CRITIC_PARAMETERS_PAPER": f"{rows['paper']['critic_parameters'] / 1e6:.2f}",
        "CRITIC_PARAMETERS_LARGE": f"{rows['large']['critic_parameters'] / 1e6:.1f}",
    }


def runner_numbers() -> dict[str, str]:
    """The two-runners benchmark of the faults table, from ``bench_runners.json`` (the first alone run)."""
    rows = json.loads((DEFAULT_RESULTS_DIR / "bench_runners.json").read_text())["rows"]
    one, two = rows[0], rows[1]
    assert one["runners"] == 1 and two["runners"] == 2 and sum(two["jobs_run"]) == sum(one["jobs_run"])
    return {
        "RUNNERS_JOBS": str(sum(one["jobs_run"])),
        "RUNNERS_ONE": f"{one['wall_s']:.1f}",
        "RUNNERS_TWO": f"{two['wall_s']:.1f}",
    }


def expected_numbers(records: list[dict]) -> dict[str, str]:
    """Every number the page prints about the records and the benchmarks, as it must print it."""
    cost = compute_time(records, workers=2)
    happo = sum(row["seconds"] for m, row in cost["per_method"].items() if m.endswith("-happo"))
    rerun = json.loads((CHECKS / f"rerun_{RERUN_JOB}.json").read_text())
    planned = {job.name for job in all_jobs(FIGURES, "paper")}  # the default list (not the extra figures')
    committed = sum(r["job"] in planned for r in records)
    return {
        "COST_TABLE": cost_table(records),
        "PART_TABLE": part_table(records),
        "COMMITTED_JOBS": str(committed),
        "EXTRA_JOBS": str(len(records) - committed),
        "PLANNED_JOBS": str(len(planned)),
        "COMMITTED_HOURS": f"{cost['seconds'] / 3600:.2f}",
        "WORKER_HOURS": f"{cost['hours_on_workers']:.2f}",
        "HAPPO_HOURS": f"{happo / 3600:.2f}",
        "RERUN_MBIT": f"{rerun['original']['processed_mbit_mean']:.2f}",
        "RERUN_S": f"{rerun['rerun']['wall_s']:,.0f}",
        "ORIGINAL_S": f"{rerun['original']['wall_s']:,.0f}",
        **scale_numbers(),
        **critic_numbers(),
        **runner_numbers(),
    }


def test_cost_table_and_job_counts_are_the_committed_records(page, flat, records):
    numbers = expected_numbers(records)
    assert numbers["COST_TABLE"] in page, (
        "book/reproducibility.md: update the cost table:\n" + numbers["COST_TABLE"]
    )
    assert numbers["PART_TABLE"] in page, (
        "book/reproducibility.md: update the table of parts:\n" + numbers["PART_TABLE"]
    )
    n = numbers
    complete = n["COMMITTED_JOBS"] == n["PLANNED_JOBS"]
    assert (
        f"all {n['PLANNED_JOBS']} planned jobs are committed"
        if complete
        else f"{n['COMMITTED_JOBS']} of the {n['PLANNED_JOBS']} planned jobs are committed so far"
    ) in flat
    assert f"counts the {n['EXTRA_JOBS']} committed jobs of `--figure large`" in flat
    assert (
        f"The committed jobs are {n['COMMITTED_HOURS']} CPU-hours of wall time, "
        f"**{n['WORKER_HOURS']} hours** when two workers"
    ) in flat
    assert f"({n['HAPPO_HOURS']} of the {n['COMMITTED_HOURS']} CPU-hours)" in flat


def kernel_numbers() -> dict[str, str]:
    """What the section "What reproduces bitwise, and where" states, from the committed drift report, the
    rerun check from other kernels and the forcing variables."""
    drift = json.loads((DEFAULT_RESULTS_DIR / "kernel_drift.json").read_text())
    levels = list(drift["levels"].values())
    records = {sum(row["records"] for row in level["kinds"].values()) for level in levels}
    bitwise = {sum(row["bitwise"] for row in level["kinds"].values()) for level in levels}
    assert len(records) == len(bitwise) == 1, "every level re-evaluates the same records"
    numpy = max(
        level["kinds"][kind]["largest_relative"]
        for level in levels
        for kind in ("heuristic", "random", "sb3")
    )
    other = json.loads((CHECKS / RERUN_OTHER_FILE).read_text())
    rows = [
        f"| `{level}` | " + " | ".join(f"`{value}`" for value in env.values()) + " |"
        for level, env in FORCED_ENVIRONMENTS.items()
    ]
    return {
        "RE_RECORDS": str(records.pop()),
        "RE_WORST": f"{drift['largest_relative']:.1e}",
        "RE_NUMPY": f"{numpy:.1e}",
        "RE_BITWISE": str(bitwise.pop()),
        "RE_MARGIN": str(round(REEVALUATION_RTOL / drift["largest_relative"])),
        "RERUN_OTHER_FILE": RERUN_OTHER_FILE,
        "RERUN_OTHER_LINES": "\n".join(rerun_lines(other)),
        "FORCING_ROWS": "\n".join(rows),
    }


def test_the_bitwise_section_states_the_committed_measurements(page, flat):
    n = kernel_numbers()
    assert (
        f"{n['RE_RECORDS']} committed evaluations with a stored policy moved by at most {n['RE_WORST']} "
        f"relative"
    ) in flat
    assert (
        f"SB3's evaluations by at most {n['RE_NUMPY']}), and {n['RE_BITWISE']} of them "
        "(a random policy's) came out bitwise"
    ) in flat
    assert f"1e-6 on every number of an evaluation, {n['RE_MARGIN']} times the largest measured" in flat
    assert f"`book/results/checks/{n['RERUN_OTHER_FILE']}`" in flat
    assert f"```\n{n['RERUN_OTHER_LINES']}\n```" in page and n["FORCING_ROWS"] in page
    # the tolerance stays well above what was measured, and the check from other kernels holds
    drift = json.loads((DEFAULT_RESULTS_DIR / "kernel_drift.json").read_text())
    assert drift["largest_relative"] * 10 < REEVALUATION_RTOL
    assert all(
        row["bitwise"] == (kind == "random")
        for level in drift["levels"].values()
        for kind, row in level["kinds"].items()
    )
    assert {level["kernels"]["torch_cpu_capability"] for level in drift["levels"].values()} >= {
        "AVX2",
        "DEFAULT",
    }
    other = json.loads((CHECKS / RERUN_OTHER_FILE).read_text())
    assert (
        other["job"] == RERUN_JOB and other["rerun"]["machine"]["kernels"]["torch_cpu_capability"] == "AVX2"
    )
    assert (other["comparison"]["kind"], other["reevaluation"]["kind"]) == ("seed spread", "tolerance")
    assert other["comparison"]["agrees"] and other["reevaluation"]["agrees"]


def test_rerun_check_is_bitwise_and_on_the_page(flat, records):
    report = json.loads((CHECKS / f"rerun_{RERUN_JOB}.json").read_text())
    assert report["job"] in {r["job"] for r in records}
    assert report["identical_evaluation"] and report["identical_curves"] and report["within_noise"]
    assert report["rerun"]["processed_mbit_mean"] == report["original"]["processed_mbit_mean"]
    n = expected_numbers(records)
    assert (
        f"evaluated it at {n['RERUN_MBIT']} Mbit per episode on the test episodes, against {n['RERUN_MBIT']} "
        f"Mbit in the record: the evaluation and the curves were bitwise identical, in {n['RERUN_S']} s of "
        f"wall time against the record's {n['ORIGINAL_S']} s"
    ) in flat
    assert sorted(path.name for path in CHECKS.iterdir()) == sorted(
        [f"rerun_{RERUN_JOB}.json", RERUN_OTHER_FILE]
    )


def test_the_cost_growth_paragraph_is_the_committed_benchmark(flat):
    n = scale_numbers()
    assert f"At the paper's scale an iteration takes {n['SCALE_BASE_S']} s" in flat
    assert (
        f"with K = 200 and U = 20, {n['SCALE_AGENTS']} times the agents, it takes {n['SCALE_TOP_RATIO']} "
        f"times as long, {n['SCALE_TOP_UPDATE_SHARE']}% of it in the update"
    ) in flat
    assert f"takes {n['SCALE_ENV_RATIO']} times as long as at the paper's scale" in flat
    assert (DEFAULT_RESULTS_DIR / "bench_scale.png").is_file()
    rows = json.loads((DEFAULT_RESULTS_DIR / "bench_scale.json").read_text())["rows"]
    assert {(r["users"], r["uavs"]) for r in rows} == {
        (k, u) for k in (20, 50, 100, 200) for u in (5, 10, 20)
    }


def test_the_critics_part_of_the_cost_is_the_committed_benchmark(flat):
    n = critic_numbers()
    assert (
        f"{n['STATE_PAPER']} numbers at the paper's scale and {n['STATE_LARGE']} at K = 100, U = 20" in flat
    )
    assert (
        f"for CKAN-HAPPO it is {n['CRITIC_SHARE_PAPER']}% of the update at the paper's scale and "
        f"{n['CRITIC_SHARE_LARGE']}% at K = 100, U = 20, "
        f"where the critics hold {n['CRITIC_PARAMETERS_LARGE']} million parameters "
        f"({n['CRITIC_PARAMETERS_PAPER']} million at the paper's scale)"
    ) in flat
    assert (
        f"its {n['COMPACT_STATE']} numbers cut the critics to {n['COMPACT_PARAMETERS']} million parameters "
        f"and CKAN-HAPPO's iteration from {n['LARGE_S']} s to {n['COMPACT_S']} s, "
        f"{n['COMPACT_RATIO']} times less"
    ) in flat


def test_the_two_runners_benchmark_is_on_the_page(flat):
    n = runner_numbers()
    assert (
        f"a smoke sweep of {n['RUNNERS_JOBS']} jobs, {n['RUNNERS_ONE']} s alone, "
        f"{n['RUNNERS_TWO']} s for two together"
    ) in flat


def test_sb3_benchmark_ratios_are_the_committed_report(flat):
    rows = json.loads((DEFAULT_RESULTS_DIR / "bench_sb3.json").read_text())["rows"]
    for key, words in (
        ("step_env_steps_per_s", "faster stepping"),
        ("train_env_steps_per_s", "faster PPO training"),
    ):
        ratio = rows["CentralizedVecEnv"][key] / rows["DummyVecEnv"][key]
        assert f"{ratio:.2f}x {words}" in flat


def test_only_the_records_of_the_reproduction_are_committed():
    """The first reproduction's flat files are gone: every result record lies under runs/."""
    stray = sorted(p.name for p in DEFAULT_RESULTS_DIR.glob("*__seed*.json"))
    assert not stray, f"result records outside {RUNS_DIR}: {stray[:3]}"
    # and every record under runs/ is a planned job: of the default list or of a figure run by name
    planned = {job.name for job in all_jobs(FIGURES + EXTRA_FIGURES, "paper")}
    unplanned = sorted(p.stem for p in RUNS_DIR.glob("*.json") if p.stem not in planned)
    assert not unplanned, f"records of no planned job under {RUNS_DIR}: {unplanned[:3]}"


PROFILED_OPS = {
    "aten::mm": "matrix products",
    "aten::convolution_backward": "the convolution's backward pass",
    "aten::scatter": "scattering the KAN basis",
    "aten::mkldnn_convolution": "the convolution's forward pass",
    "aten::copy_": "copies",
    "aten::addmm": "matrix products with a bias",
    "aten::threshold_backward": "the ReLU's backward pass",
}


def test_the_seed_batching_paragraph_is_the_committed_benchmark(flat):
    report = json.loads((DEFAULT_RESULTS_DIR / "bench_seed_batching.json").read_text())
    rows = report["rows"]
    update = {r["kind"]: r["vmap_over_loop"] for r in rows if (r["agent"], r["phase"]) == ("user", "update")}
    others = [r["vmap_over_loop"] for r in rows if (r["agent"], r["phase"]) != ("user", "update")]
    assert (
        f"the vmapped call takes {update['ckan']:.2f} times as long as the loop for the CKAN actor, "
        f"{update['cnn']:.2f} times for the CNN and {update['mlp']:.2f} times for the MLP"
    ) in flat
    assert f"it takes {min(others):.2f} to {max(others):.2f} times as long" in flat
    assert min(update.values()) > 1  # the paragraph's conclusion: no gain at the update's batch
    assert max(r["max_gradient_gap"] for r in rows) < 1e-6 and "(below 1e-6)" in flat
    parts = [f"{100 * row['share']:.0f}% in {PROFILED_OPS[row['op']]}" for row in report["profile"][:4]]
    assert f"puts {', '.join(parts[:-1])} and {parts[-1]} of its own CPU time" in flat


def test_the_policies_left_out_are_the_large_networks_and_would_overflow_the_budget(flat):
    from mcs.agents.train import TrainingRun
    from mcs.experiments import LEARNED_METHODS, figure_jobs, large_study_points, policy_committed
    from mcs.model.config import ScenarioConfig

    cfg = ScenarioConfig(**large_study_points("paper")["K=100, U=20"])
    parameters = {
        m: sum(TrainingRun(m, cfg, episodes=32, seed=0, num_envs=1).result().policy.num_parameters().values())
        for m in LEARNED_METHODS
    }
    millions = (
        ", ".join(f"{parameters[m] / 1e6:.1f}" for m in LEARNED_METHODS[:2])
        + f" and {parameters[LEARNED_METHODS[2]] / 1e6:.1f}"
    )
    left_out = [j for j in figure_jobs("large", "paper") if not policy_committed(j)]
    size = 4 * sum(parameters[j.method] for j in left_out)  # float32
    assert f"their actors hold {millions} million parameters (CKAN-, CNN- and MLP-HAPPO)" in flat
    assert f"about {size / 1e6:.0f} MB for the fifteen policies" in flat and len(left_out) == 15
    committed = sum(p.stat().st_size for p in Path(DEFAULT_RESULTS_DIR).rglob("*") if p.is_file())
    assert committed + size > 150e6, "the large network's policies would fit: commit them"


def test_the_speed_section_is_the_committed_old_against_new_report(page, flat):
    report = json.loads((DEFAULT_RESULTS_DIR / "bench_speed.json").read_text())
    assert report["commits"]["old"].startswith("b545a7a") and report["commits"]["new"].startswith("142f909")
    assert "(`b545a7a`)" in flat and "(`142f909`)" in flat
    labels = {"ckan-happo": "CKAN-HAPPO", "cnn-happo": "CNN-HAPPO", "mlp-happo": "MLP-HAPPO"}
    for algo, row in report["train"].items():
        assert (
            f"| {labels[algo]} | {row['old_s']:.1f} s | {row['new_s']:.1f} s | {row['ratio']:.2f} |" in page
        )
        assert len(row["runs"]["old"]) == len(row["runs"]["new"]) == 3
    old_ckan = report["train"]["ckan-happo"]["runs"]["old"]
    assert f"the old CKAN-HAPPO run took {min(old_ckan):.0f}-{max(old_ckan):.0f} s there" in flat
    learned = {a: r["last_tenth_mbit"] for a, r in report["train"].items()}
    ckan_learned = learned["ckan-happo"]
    assert f"CKAN-HAPPO {ckan_learned['old'][0]:.2f} (old) and {ckan_learned['new'][0]:.2f} Mbit" in flat
    mpe = report["mpe"]
    assert (
        f"takes {mpe['old']['s_per_iteration']:.3f} s per iteration of 500 steps before and "
        f"{mpe['new']['s_per_iteration']:.3f} s after ({mpe['ratio']:.2f} times as fast"
    ) in flat
    assert f"is {mpe['old']['env_step_s']:.3f} and {mpe['new']['env_step_s']:.3f} s of it" in flat
    assert f"{100 * mpe['new']['env_step_s'] / mpe['new']['s_per_iteration']:.0f}% of an iteration" in flat
    bound = mpe["new"]["s_per_iteration"] / mpe["new"]["env_step_s"]
    assert f"at most {bound:.2f} times as fast" in flat
    levers = report["levers"]
    assert f"{levers['eager, freed memory returned']['pass_s']:.4f} s with memory returned" in flat
    assert f"{levers['eager, freed memory kept']['pass_s']:.4f} s with it kept" in flat
    compiled = levers["torch.compile, freed memory kept"]
    assert f"takes {compiled['pass_s']:.4f} s instead of" in flat
    assert f"first pass of {compiled['first_pass_s']:.1f} s" in flat
    for mark, words in (("440000", "At 0.44 M steps"), ("860000", "at 0.86 M steps")):
        learn = report["learn"][mark]
        seeds = learn["seeds"]
        old = sum(learn["old"][str(s)] for s in seeds) / len(seeds)
        new = sum(learn["new"][str(s)] for s in seeds) / len(seeds)
        differences = ", ".join(f"{learn['new'][str(s)] - learn['old'][str(s)]:+.2f}" for s in seeds)
        assert f"{old:.2f}" in flat and f"{new:.2f}" in flat, words
        assert differences in flat, (words, differences)
    machine = report["machine"]
    ckan = {
        side: next(r for r in machine[side]["rows"] if r["algo"] == "ckan-happo") for side in ("old", "new")
    }
    share = {side: 100 * ckan[side]["parts"]["actors"]["share"] for side in ckan}
    peak = {side: machine[side]["peak_gflop_per_s"] for side in ckan}
    rate = {side: 100 * ckan[side]["parts"]["actors"]["gflop_per_s"] / peak[side] for side in ckan}
    assert (
        f"the CKAN actors took {share['old']:.0f}% of an update at {rate['old']:.0f}% of the float32 peak"
        in flat
    )
    assert f"the actors take {share['new']:.0f}% at {rate['new']:.0f}%" in flat
