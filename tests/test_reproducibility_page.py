"""The numbers of ``book/reproducibility.md`` against the committed files they come from.

The page is plain text, not executed, so this test recomputes what it states: the table of what the
reproduction cost (``mcs.experiments.compute_time`` over every committed ``paper``-budget file), the
rerun checks under ``book/results/checks/`` and the SB3 environment benchmark
(``book/results/bench_sb3.json``), and requires the page to print exactly those numbers. A new or
changed result file fails the test until the page is updated (:func:`cost_table` prints the table).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mcs.experiments import DEFAULT_RESULTS_DIR, compute_time, load_results
from mcs.plotting import METHOD_LABELS

PAGE = Path(__file__).resolve().parent.parent / "book" / "reproducibility.md"
CHECKS = DEFAULT_RESULTS_DIR / "checks"
LABELS = {**METHOD_LABELS, "cnnmatched-happo": "CNN + matched MLP head", "sb3-ppo": "SB3 PPO"}


@pytest.fixture(scope="module")
def page() -> str:
    return PAGE.read_text()


@pytest.fixture(scope="module")
def flat(page) -> str:
    """The page with every run of white space (line breaks included) as one space."""
    return " ".join(page.split())


@pytest.fixture(scope="module")
def records() -> list[dict]:
    return load_results(budget="paper")


def cost_table(records: list[dict]) -> str:
    """The markdown table that the page must contain."""
    cost = compute_time(records, workers=2)
    lines = ["| method | jobs | CPU-hours | mean seconds per job |", "|---|---|---|---|"]
    for method, row in cost["per_method"].items():
        lines.append(f"| {LABELS[method]} | {row['jobs']} | {row['seconds'] / 3600:.2f} | {row['mean_s']:.0f} |")
    lines.append(f"| all | {cost['jobs']} | {cost['seconds'] / 3600:.2f} | |")
    return "\n".join(lines)


def rerun_reports() -> list[dict]:
    return [json.loads(path.read_text()) for path in sorted(CHECKS.glob("rerun_*.json"))]


def test_cost_table_is_the_committed_files(page, flat, records):
    assert cost_table(records) in page, "book/reproducibility.md: update the cost table:\n" + cost_table(records)
    cost = compute_time(records, workers=2)
    assert f"The job list is {cost['seconds'] / 3600:.2f} CPU-hours" in flat
    assert f"**{cost['hours_on_workers']:.2f} hours** on the 2-core machine ({cost['hours_on_workers']:.3f} h)" in flat
    happo = sum(row["seconds"] for m, row in cost["per_method"].items() if m.endswith("-happo"))
    assert f"({happo / 3600:.2f} CPU-hours of the {cost['seconds'] / 3600:.2f})" in flat


def test_rerun_checks_are_bitwise_and_on_the_page(flat, records):
    reports = rerun_reports()
    names = {r["job"] for r in records}
    assert reports and all(r["job"] in names for r in reports)
    assert all(r["identical_evaluation"] and r["identical_curves"] and r["within_noise"] for r in reports)
    original = sum(r["original"]["wall_s"] for r in reports)
    rerun = sum(r["rerun"]["wall_s"] for r in reports)
    total = compute_time(records)["seconds"] - original + rerun
    assert f"The {len(reports)} runs of the default scenario" in flat
    assert f"in {rerun:,.0f} s against the files' {original:,.0f} s" in flat
    assert f"the job list is {total / 3600:.2f} CPU-hours, **{total / 2 / 3600:.2f} hours** on 2 cores" in flat
    example = next(r for r in reports if r["job"] == "paper__mlp-happo__default__f9065f__seed0")
    assert example["rerun"]["processed_mbit_mean"] == example["original"]["processed_mbit_mean"]
    assert flat.count(f"{example['original']['processed_mbit_mean']:.2f} Mbit") == 2


def test_sb3_benchmark_ratios_are_the_committed_report(flat):
    rows = json.loads((DEFAULT_RESULTS_DIR / "bench_sb3.json").read_text())["rows"]
    for key, words in (("step_env_steps_per_s", "faster stepping"), ("train_env_steps_per_s", "faster PPO training")):
        ratio = rows["CentralizedVecEnv"][key] / rows["DummyVecEnv"][key]
        assert f"{ratio:.2f}x {words}" in flat
