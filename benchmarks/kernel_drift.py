"""How far a committed evaluation moves on other kernels: ``python -m benchmarks.kernel_drift``.

Every committed record with a stored policy (``book/results/runs/``) is evaluated again on its own
test episodes, one torch thread, as ``run_job`` evaluated it, under this machine's own kernels and
under each forced lower level of :data:`mcs.core.machine.FORCED_ENVIRONMENTS` (each in a process of its
own, since the kernels are chosen when torch and NumPy load). Per level it reports the kernels that ran
(:func:`mcs.core.kernels.kernel_info`), how many evaluations came out bitwise identical, and the largest
relative difference of any number of an evaluation from its record, per kind of policy: the measurement
behind :data:`mcs.core.kernels.REEVALUATION_RTOL`. ``--limit N`` takes the first N records of each kind.

Results go to ``book/results/kernel_drift.json`` and ``.txt`` (:func:`mcs.experiments.write_report`);
the reproducibility page reads them.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from mcs.core.machine import FORCED_ENVIRONMENTS, forced_environment

OUT = Path("book/results/kernel_drift.json")


def _measure(limit: int | None) -> dict:
    """This process's kernels and, per kind of policy, what re-evaluating its records gave."""
    import torch

    from mcs.core.kernels import kernel_info, relative_difference
    from mcs.experiments import RUNS_DIR, job_from_record, load_results, policy_committed, reevaluate

    torch.set_num_threads(1)
    kinds: dict[str, dict] = {}
    for record in load_results(RUNS_DIR):
        kind = record.get("policy", {}).get("kind")
        if kind is None or not policy_committed(job_from_record(record)):
            continue  # no policy, or one the repository leaves out
        row = kinds.setdefault(
            kind, {"records": 0, "bitwise": 0, "largest_relative": 0.0, "largest_job": None}
        )
        if limit is not None and row["records"] >= limit:
            continue
        again = reevaluate(record, RUNS_DIR)
        difference = relative_difference(again, record["evaluation"])
        row["records"] += 1
        row["bitwise"] += again == record["evaluation"]
        if difference > row["largest_relative"]:
            row["largest_relative"], row["largest_job"] = difference, record["job"]
    return {"kernels": kernel_info(), "kinds": dict(sorted(kinds.items()))}


def _run_level(level: str, limit: int | None) -> dict:
    """:func:`_measure` in a fresh process with ``level``'s forcing variables (``"unforced"``: none)."""
    env = forced_environment(None if level == "unforced" else level)
    command = [sys.executable, "-m", "benchmarks.kernel_drift", "--measure"]
    if limit is not None:
        command += ["--limit", str(limit)]
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def bench_kernel_drift(limit: int | None, out: Path) -> list[str]:
    from mcs.experiments import write_report

    levels = {level: _run_level(level, limit) for level in ("unforced", *FORCED_ENVIRONMENTS)}
    lines = ["Committed evaluations re-evaluated under each kernel level (one torch thread)", ""]
    for level, result in levels.items():
        kernels = result["kernels"]
        lines.append(
            f"{level}: torch {kernels['torch_cpu_capability']}, NumPy loops "
            f"{'+'.join(kernels['numpy_dispatch']) or 'baseline'}"
        )
        for kind, row in result["kinds"].items():
            lines.append(
                f"  {kind:<10} {row['records']:4d} records, {row['bitwise']:4d} bitwise identical, "
                f"largest relative difference {row['largest_relative']:.1e}"
            )
    worst = max(row["largest_relative"] for result in levels.values() for row in result["kinds"].values())
    lines += ["", f"largest relative difference at any level: {worst:.1e}"]
    write_report(out, {"limit": limit, "levels": levels, "largest_relative": worst}, lines)
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--limit", type=int, default=None, help="at most this many records of each kind")
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--measure", action="store_true", help="measure in this process only; print JSON")
    args = parser.parse_args(argv)
    if args.measure:
        print(json.dumps(_measure(args.limit)))
    else:
        print("\n".join(bench_kernel_drift(args.limit, args.out)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
