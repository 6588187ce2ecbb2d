"""mcs.core.kernels: what records say of their kernels, how a number is held against a committed one, and
that every test that does so goes through it."""

from __future__ import annotations

import ast
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy import stats

from mcs.core.kernels import (
    REEVALUATION_RTOL,
    UNKNOWN,
    compare_evaluation,
    compare_retraining,
    kernel_difference,
    kernel_info,
    level_changes_kernels,
    numpy_dispatch,
    prediction_interval,
    relative_difference,
)
from mcs.core.machine import (
    FORCED_ENVIRONMENTS,
    FORCING_VARIABLES,
    KERNEL_CPU_FLAGS,
    cpu_flags,
    forced_environment,
)
from mcs.experiments import machine_info

TESTS = Path(__file__).resolve().parent
EVALUATION = {
    "processed_mbit_mean": 1010.1305772834501,
    "processed_mbit_ci95": float("nan"),
    "episodes": 64,
    "processed_mbit_episodes": [908.8325838314902, 808.8934145526384],
}


def _machine(capability="AVX512", **kernels):
    here = machine_info()
    return {**here, "kernels": {**here["kernels"], "torch_cpu_capability": capability, **kernels}}


def _moved(evaluation: dict, relative: float) -> dict:
    return {**evaluation, "processed_mbit_mean": evaluation["processed_mbit_mean"] * (1 + relative)}


def test_kernel_info_names_what_decides_the_kernels():
    info = kernel_info()
    assert info["torch_cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert info["threads"] == torch.get_num_threads()
    assert set(info["cpu_flags"]) <= set(KERNEL_CPU_FLAGS) and info["cpu_flags"] == cpu_flags()
    assert info["mkl"] and info["onednn"] and info["mkl"] in torch.__config__.show()
    assert {name: os.environ[name] for name in FORCING_VARIABLES if os.environ.get(name)} == info["forced"]
    assert machine_info()["kernels"] == info


def _kernel_info_in(env: dict) -> dict:
    """:func:`kernel_info` of a fresh process with the environment ``env``."""
    script = "from mcs.core.kernels import kernel_info; import json; print(json.dumps(kernel_info()))"
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout)


@pytest.mark.parametrize("level", sorted(FORCED_ENVIRONMENTS))
def test_a_forced_level_takes(level):
    """Under a level's variables (``make kernels`` sets them for a whole test run) torch and NumPy run it."""
    info = _kernel_info_in(forced_environment(level))
    assert info["torch_cpu_capability"] == level.upper() and info["forced"] == FORCED_ENVIRONMENTS[level]
    assert not set(FORCED_ENVIRONMENTS[level]["NPY_DISABLE_CPU_FEATURES"].split(",")) & set(
        info["numpy_dispatch"]
    )
    if os.environ.get("ATEN_CPU_CAPABILITY") == level:  # this very process, forced
        assert kernel_info()["torch_cpu_capability"] == level.upper()
        assert not set(os.environ["NPY_DISABLE_CPU_FEATURES"].split(",")) & set(numpy_dispatch())


def test_the_same_kernels_demand_bitwise_identity():
    here = machine_info()
    same = compare_evaluation(dict(EVALUATION), EVALUATION, here, here)
    assert (same.kind, same.agrees, same.statement) == ("bitwise", True, "bitwise identical")
    moved = compare_evaluation(_moved(EVALUATION, 1e-12), EVALUATION, here, here)
    assert (moved.kind, moved.agrees) == ("bitwise", False)
    assert moved.statement == "NOT bitwise identical, though the kernels are the same"


def test_other_kernels_are_held_to_the_tolerance_and_say_which():
    here, record = machine_info(), _machine("AVX512")
    here["kernels"]["torch_cpu_capability"] = "AVX2"
    close = compare_evaluation(_moved(EVALUATION, 4e-10), EVALUATION, record, here)
    assert (close.kind, close.agrees) == ("tolerance", True)
    assert close.statement == (
        "within 1e-06 of the record (largest relative difference 4.0e-10): "
        "another CPU capability (AVX2 here, AVX512 in the record)"
    )
    far = compare_evaluation(_moved(EVALUATION, 3 * REEVALUATION_RTOL), EVALUATION, record, here)
    assert (far.kind, far.agrees) == ("tolerance", False) and far.statement.startswith("NOT within 1e-06")
    # a count or a key is never within a tolerance
    assert not compare_evaluation({**EVALUATION, "episodes": 63}, EVALUATION, record, here).agrees
    assert not compare_evaluation({**EVALUATION, "extra": 1.0}, EVALUATION, record, here).agrees
    # bitwise on other kernels is still bitwise, and says so
    lucky = compare_evaluation(dict(EVALUATION), EVALUATION, record, here)
    assert lucky.agrees and lucky.statement.startswith("bitwise identical, though another CPU capability")


def test_a_record_without_kernels_reads_as_unknown():
    old = {key: value for key, value in machine_info().items() if key != "kernels"}
    assert kernel_difference(old, machine_info()) == UNKNOWN
    comparison = compare_evaluation(_moved(EVALUATION, 1e-9), EVALUATION, old, machine_info())
    assert comparison.kind == "tolerance" and comparison.agrees and comparison.statement.endswith(UNKNOWN)


def test_kernel_difference_names_every_field_that_differs():
    here = machine_info()
    record = _machine(
        here["kernels"]["torch_cpu_capability"],
        numpy_dispatch=["X86_V3", "X86_V4"],
        threads=7,
        forced={"ATEN_CPU_CAPABILITY": "avx2"},
    )
    record["torch"] = "2.0.0"
    words = kernel_difference(record, here).split("; ")
    assert words[0] == f"another PyTorch ({here['torch']} here, 2.0.0 in the record)"
    assert (
        f"other NumPy loops ({'+'.join(here['kernels']['numpy_dispatch']) or 'none'} here, "
        "X86_V3+X86_V4 in the record)"
    ) in words
    assert f"another number of threads ({here['kernels']['threads']} here, 7 in the record)" in words
    assert any(word.startswith("other forced kernels") for word in words) and len(words) == 4


def test_relative_difference_over_nested_values():
    assert relative_difference(EVALUATION, EVALUATION) == 0.0  # NaN equals NaN here
    moved = {**EVALUATION, "processed_mbit_episodes": [908.8325838314902, 808.8934145526384 * (1 + 2e-9)]}
    assert math.isclose(relative_difference(moved, EVALUATION), 2e-9, rel_tol=1e-6)
    assert relative_difference([1.0], [1.0, 2.0]) == math.inf and relative_difference("a", 1.0) == math.inf
    assert relative_difference(0.0, -0.0) == 0.0


def test_the_prediction_interval_of_a_new_seed():
    means = [1060.0, 1065.0, 1071.0, 1058.0, 1066.0]
    low, high = prediction_interval(means)
    half = stats.t.ppf(0.975, 4) * np.std(means, ddof=1) * math.sqrt(1 + 1 / 5)
    assert (low, high) == pytest.approx((np.mean(means) - half, np.mean(means) + half))
    with pytest.raises(ValueError, match="seed_means"):
        prediction_interval([1.0])


def test_a_retraining_on_other_kernels_is_held_to_the_seed_spread():
    here, record = machine_info(), {"machine": _machine("AVX512"), "evaluation": EVALUATION}
    here["kernels"]["torch_cpu_capability"] = "AVX2"
    means = [1000.0, 1010.0, 1020.0]
    low, high = prediction_interval(means)
    inside = compare_retraining(_moved(EVALUATION, 5e-3), record, False, means, here)
    assert (inside.kind, inside.agrees) == ("seed spread", True)
    assert inside.statement == (
        f"within the seed-to-seed spread: 1015.2 Mbit, the 95% prediction interval of a "
        f"new seed from the job's 3 seeds [{low:.1f}, {high:.1f}]: another CPU "
        "capability (AVX2 here, AVX512 in the record)"
    )
    outside = compare_retraining({**EVALUATION, "processed_mbit_mean": high + 1}, record, False, means, here)
    assert not outside.agrees and outside.statement.startswith("OUTSIDE the seed-to-seed spread")
    # one seed: the record's interval over its test episodes
    one = {"machine": record["machine"], "evaluation": {**EVALUATION, "processed_mbit_ci95": 2.0}}
    assert compare_retraining(_moved(EVALUATION, 1e-3), one, False, [1010.0], here).agrees
    assert not compare_retraining(_moved(EVALUATION, 3e-3), one, False, [1010.0], here).agrees
    # the same kernels: bitwise or nothing, curves included
    same = {"machine": machine_info(), "evaluation": EVALUATION}
    assert compare_retraining(dict(EVALUATION), same, True, means, machine_info()).agrees
    assert not compare_retraining(dict(EVALUATION), same, False, means, machine_info()).agrees


# Kernel-sensitive tests: they compute a number again (RECOMPUTING) and hold it against a record read back
# (READING). Each must judge it with mcs.core.kernels (JUDGING), never with == on a record's evaluation.
RECOMPUTING = {
    "evaluate",
    "evaluate_policy",
    "reevaluate",
    "run_job",
    "rerun_check",
    "reevaluation_check",
    "train",
    "train_happo",
    "reproduce",
}
READING = {"load_results", "read_record", "load_record_policy", "load_report"}
JUDGING = {"compare_evaluation", "compare_retraining", "reevaluation_check", "prediction_interval"}
COMMITTED = {"RUNS_DIR", "DEFAULT_RESULTS_DIR", "CHECKS"}


def _names(node) -> tuple[set[str], set[str]]:
    """The functions ``node`` calls and the names it reads."""
    calls = {
        c.func.id if isinstance(c.func, ast.Name) else c.func.attr
        for c in ast.walk(node)
        if isinstance(c, ast.Call) and isinstance(c.func, ast.Name | ast.Attribute)
    }
    return calls, {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}


def kernel_sensitive_tests() -> dict[str, ast.FunctionDef]:
    """Every test that recomputes a number and holds it against a committed record (directly, or through
    a fixture of its module that reads the committed folders)."""
    found = {}
    for path in sorted(TESTS.glob("test_*.py")):
        tree = ast.parse(path.read_text())
        functions = [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)]
        committed_fixtures = {
            f.name for f in functions if not f.name.startswith("test_") and _names(f)[1] & COMMITTED
        }
        for function in functions:
            if not function.name.startswith("test_"):
                continue
            calls, names = _names(function)
            reads_committed = names & COMMITTED or {a.arg for a in function.args.args} & committed_fixtures
            if calls & RECOMPUTING and (calls & READING or reads_committed) and reads_committed:
                found[f"{path.name}::{function.name}"] = function
    return found


def _compares_an_evaluation_with_eq(function: ast.FunctionDef) -> bool:
    for node in ast.walk(function):
        if isinstance(node, ast.Compare) and any(isinstance(op, ast.Eq | ast.NotEq) for op in node.ops):
            if "evaluation" in ast.unparse(node):
                return True
    return False


def test_every_kernel_sensitive_test_goes_through_the_one_helper():
    found = kernel_sensitive_tests()
    assert "test_committed_results.py::test_a_sample_of_stored_policies_reevaluates_to_its_record" in found
    for name, function in found.items():
        assert _names(function)[0] & JUDGING, (
            f"{name} compares with a committed record without mcs.core.kernels"
        )
        assert not _compares_an_evaluation_with_eq(function), (
            f"{name} compares a committed evaluation with =="
        )


def test_the_scan_catches_a_test_that_compares_with_eq(tmp_path):
    bad = ast.parse(
        "def test_x(records):\n    again = evaluate(load_record_policy(r, RUNS_DIR))\n"
        "    assert again == r['evaluation']\n"
    ).body[0]
    assert _compares_an_evaluation_with_eq(bad) and not _names(bad)[0] & JUDGING


def _kernels_command(*args: str, env: dict | None = None) -> str:
    done = subprocess.run(
        [sys.executable, "-m", "mcs", "kernels", *args],
        capture_output=True,
        text=True,
        check=True,
        env=env,
        cwd=TESTS.parent,
    )
    return done.stdout


def test_the_kernels_command_says_what_runs_here_and_what_a_record_ran(tmp_path):
    printed = _kernels_command()
    assert f"torch CPU capability  {torch.backends.cpu.get_cpu_capability()}" in printed
    old = TESTS.parent / "book" / "results" / "runs" / "paper__mlp-happo__default__f9065f__seed0.json"
    assert _kernels_command("--record", str(old)).splitlines()[-1] == f"against {old.name}: {UNKNOWN}"
    torch.set_num_threads(1)
    fresh = tmp_path / "fresh.json"
    fresh.write_text(json.dumps({"machine": machine_info()}))
    assert _kernels_command("--record", str(fresh)).endswith(
        "the same kernels: its numbers reproduce bitwise here\n"
    )


def test_a_level_is_skipped_only_where_it_runs_the_kernels_already_running():
    unforced = forced_environment(None)
    words = " ".join(f"{k}={v}" for k, v in FORCED_ENVIRONMENTS["default"].items())
    assert (
        _kernels_command("--force", "default", env=unforced).strip() == words
    )  # no CPU runs baseline loops unforced
    forced = forced_environment("default")
    assert _kernels_command("--force", "default", "--only-if-other", env=forced) == ""
    own = _kernel_info_in(unforced)  # this CPU's own kernels, whatever this test process was forced to
    other = own["torch_cpu_capability"] != "AVX2" or "X86_V4" in own["numpy_dispatch"]
    assert bool(_kernels_command("--force", "avx2", "--only-if-other", env=unforced)) == other
    with pytest.raises(ValueError, match="level"):
        level_changes_kernels("avx512")


def test_a_forced_environment_drops_every_forcing_variable_and_sets_the_levels():
    base = {"PATH": "/bin", "ATEN_CPU_CAPABILITY": "avx2", "NPY_DISABLE_CPU_FEATURES": "X86_V4"}
    assert forced_environment(None, base) == {"PATH": "/bin"}
    assert forced_environment("default", base) == {"PATH": "/bin", **FORCED_ENVIRONMENTS["default"]}
    with pytest.raises(ValueError, match="level must be None or one of"):
        forced_environment("avx512", base)
