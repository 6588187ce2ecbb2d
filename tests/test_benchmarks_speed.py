"""The old-against-new benchmark (benchmarks/speed.py): what it runs, on which code, and how it reads."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from benchmarks.speed import REPO, SIDES, WORKER, assemble, plan, resolve, unpack
from mcs.core.atomic import write_json_atomic


def test_every_timing_runs_on_both_sides_in_turn_and_the_order_swaps_each_repeat():
    todo = plan(("train", "mpe"), repeats=2, seeds=(), episodes=100)
    names = [name for name, *_ in todo]
    assert len(names) == len(set(names)) == 2 * (3 + 1) * 2
    first, second = todo[0], todo[1]
    assert first[1:3] == second[1:3] and (first[3], second[3]) == SIDES  # the same run, old then new
    swapped = [t for t in todo if t[0].startswith("train-ckan-happo-100-r1")]
    assert [t[3] for t in swapped] == list(reversed(SIDES))
    learn = plan(("learn",), repeats=3, seeds=(4, 7), episodes=100)
    assert [(t[2]["seed"], t[3]) for t in learn] == [(4, "old"), (4, "new"), (7, "old"), (7, "new")]


def test_the_report_reads_its_ratios_and_its_learning_from_the_run_files(tmp_path):
    def run(name, task, side, args, result):
        write_json_atomic(
            tmp_path / f"{name}.json", {"side": side, "task": task, "args": args, "result": result}
        )

    for repeat, (old, new) in enumerate([(120.0, 60.0), (130.0, 62.0), (200.0, 70.0)]):
        for side, wall in (("old", old), ("new", new)):
            run(
                f"train-ckan-happo-r{repeat}-{side}",
                "train",
                side,
                {"algo": "ckan-happo"},
                {"wall_s": wall, "last_tenth_processed_mbit": 1000.0 + wall},
            )
    for seed, (old, new) in enumerate([(-30.0, -29.0), (-31.0, -31.5)]):
        for side, value in (("old", old), ("new", new)):
            args = {"seed": seed}
            result = {"team_reward_at": {"440000": value - 2.0, "860000": value}}
            run(f"learn-s{seed}-{side}", "mpe_learn", side, args, result)
    data, lines = assemble(tmp_path)
    ckan = data["train"]["ckan-happo"]
    assert (ckan["old_s"], ckan["new_s"]) == (130.0, 62.0)  # medians, not means
    assert ckan["ratio"] == pytest.approx(130.0 / 62.0)
    assert ckan["last_tenth_mbit"] == {"old": [1120.0, 1130.0, 1200.0], "new": [1060.0, 1062.0, 1070.0]}
    assert data["learn"]["860000"]["seeds"] == [0, 1]
    assert data["learn"]["860000"]["new"] == {0: -29.0, 1: -31.5}
    assert any("2.10x" in line for line in lines)
    assert any("+1.00, -0.50" in line for line in lines)
    assert "cnn-happo" not in data["train"]  # no runs, no row


def test_the_worker_imports_the_package_of_the_tree_it_is_given(tmp_path):
    tree = unpack(resolve("HEAD"), tmp_path / "tree")
    assert (tree / "mcs" / "__init__.py").exists() and (tree / "benchmarks").exists()
    probe = (
        f"import sys; sys.argv = ['w']; sys.path.insert(0, {str(WORKER.parent)!r}); import speed_worker; "
        f"speed_worker.use_tree(__import__('pathlib').Path({str(tree)!r})); import mcs; print(mcs.__file__)"
    )
    found = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, cwd=tmp_path
    )
    assert found.stdout.strip().startswith(str(tree))
    assert not found.stdout.strip().startswith(str(REPO / "mcs"))
    # and a measurement's answer is one JSON line
    answer = subprocess.run(
        [
            sys.executable,
            str(WORKER),
            str(tree),
            "actor_pass",
            json.dumps({"keep_memory": True, "compiled": False, "repeats": 1}),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    result = json.loads(answer.stdout.strip().splitlines()[-1])
    assert result["pass_s"] > 0 and result["first_pass_s"] > 0
