"""Two runners on one folder against one alone: ``python -m benchmarks.runners [--out FILE.json]``.

Runs the same smoke sweep (``python -m mcs reproduce --budget smoke --figure 5`` for the heuristic, the
random policy, MLP- and CKAN-HAPPO) into a fresh folder three times, side by side in one run: one
runner alone, then two runners started together on one folder, then one alone again (so that a
drift of the machine shows). The two runners share the jobs through their claims (``mcs.experiments.claims``):
the report gives the wall time of each case and how many jobs each runner ran, which must add up to
the sweep's jobs.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

METHODS = ("heuristic", "random", "mlp-happo", "ckan-happo")
DEFAULT_OUT = Path(__file__).resolve().parent.parent / "book" / "results" / "bench_runners.json"
REPO = Path(__file__).resolve().parent.parent


def _command(out: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "mcs",
        "reproduce",
        "--budget",
        "smoke",
        "--figure",
        "5",
        "--no-progress",
        "--out",
        str(out),
    ] + [arg for method in METHODS for arg in ("--method", method)]


def _jobs_run(output: str) -> int:
    return int(output.split(" job(s) run")[0].split()[-1])


def sweep(runners: int) -> dict:
    """``runners`` reproduce commands started together on one fresh folder: wall time and jobs each."""
    env = dict(os.environ, PYTHONHASHSEED="0")
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        processes = [
            subprocess.Popen(
                _command(Path(folder)),
                cwd=REPO,
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
            for _ in range(runners)
        ]
        outputs = [process.communicate()[0] for process in processes]
        wall = time.perf_counter() - start
    if any(process.returncode for process in processes):
        raise RuntimeError("a runner failed:\n" + "\n".join(outputs))
    return {"runners": runners, "wall_s": wall, "jobs_run": [_jobs_run(output) for output in outputs]}


def bench_runners(out: Path | None = DEFAULT_OUT) -> list[dict]:
    rows = [sweep(1), sweep(2), sweep(1)]
    lines = [f"smoke sweep of {sum(rows[0]['jobs_run'])} jobs ({', '.join(METHODS)}), one folder"]
    for row in rows:
        lines.append(f"{row['runners']} runner(s): {row['wall_s']:6.1f} s, jobs run {row['jobs_run']}")
    print("\n".join(lines))
    if out is not None:
        from mcs.experiments import write_report

        write_report(out, {"methods": list(METHODS), "rows": rows}, lines)
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.runners", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON report (and .txt beside it)")
    bench_runners(parser.parse_args(argv).out)


if __name__ == "__main__":
    main()
