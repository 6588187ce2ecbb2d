"""``python -m mcs reproduce`` and ``python -m mcs rerun``: their options and what they run."""

from __future__ import annotations

from pathlib import Path

from mcs.experiments.jobs import BUDGETS, EXTRA_FIGURES, FIGURES, all_jobs
from mcs.experiments.methods import METHODS
from mcs.experiments.overrides import parse_scenario
from mcs.experiments.reproduction import is_done, reproduce
from mcs.experiments.results import RUNS_DIR, rerun_check
from mcs.experiments.run import CHECKPOINT_EVERY_S


def add_reproduce_arguments(parser) -> None:
    """The options of ``python -m mcs reproduce``."""
    parser.add_argument(
        "--figure",
        default="all",
        choices=FIGURES + EXTRA_FIGURES + ("all",),
        help="which figure's jobs to run (3 and 4 share their jobs; all: every one of "
        f"{', '.join(FIGURES)}, so not {', '.join(EXTRA_FIGURES)})",
    )
    parser.add_argument(
        "--seeds", type=int, default=None, help="seeds per curve / point (default: the budget's)"
    )
    parser.add_argument("--jobs", type=int, default=1, help="worker processes")
    parser.add_argument("--budget", default="paper", choices=tuple(BUDGETS))
    parser.add_argument("--out", type=Path, default=RUNS_DIR, help="result folder")
    parser.add_argument(
        "--method",
        action="append",
        choices=tuple(METHODS),
        dest="methods",
        help="run only this method's jobs (repeatable; default: every method)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no tqdm bar")
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="local:N|tcp://HOST:PORT",
        help="run the jobs on a Dask cluster: a LocalCluster of N workers, or a running "
        "dask scheduler (default: --jobs local processes)",
    )
    parser.add_argument(
        "--checkpoint-every",
        type=float,
        default=CHECKPOINT_EVERY_S,
        metavar="SECONDS",
        help="save a running HAPPO job's training state in the result folder this often, "
        "and go on from it when run again (default: %(default)g; 0: every iteration)",
    )
    parser.add_argument(
        "--shared-folder",
        action="store_true",
        help="the Dask workers see --out at the same path (a shared file system): a HAPPO job "
        "cut off on one worker goes on from its checkpoint on the next",
    )
    parser.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        dest="scenario",
        help="start every job from this ScenarioConfig change (repeatable; use your own --out)",
    )


def cmd_reproduce(args) -> int:
    figures = FIGURES if args.figure == "all" else (args.figure,)
    methods = tuple(args.methods) if args.methods else None
    base = parse_scenario(args.scenario or [])
    total = len(all_jobs(figures, args.budget, args.seeds, methods, base))
    ran = reproduce(
        figures,
        budget=args.budget,
        seeds=args.seeds,
        jobs=args.jobs,
        out_dir=args.out,
        progress=not args.no_progress,
        methods=methods,
        base=base,
        scheduler=args.scheduler,
        checkpoint_every_s=args.checkpoint_every,
        shared_folder=args.shared_folder,
    )
    done = sum(is_done(args.out, job) for job in all_jobs(figures, args.budget, args.seeds, methods, base))
    print(
        f"{len(ran)} job(s) run, {done - len(ran)} already done, {total - done} still to run; "
        f"results in {args.out}"
    )
    return 0


def add_rerun_arguments(parser) -> None:
    """The options of ``python -m mcs rerun``."""
    parser.add_argument(
        "result", type=Path, help="a result file, e.g. book/results/paper__mlp-happo__...json"
    )
    parser.add_argument("--out", type=Path, default=None, help="write the comparison report (JSON) here")


def rerun_lines(report: dict) -> list[str]:
    """What ``python -m mcs rerun`` prints of a :func:`~mcs.experiments.results.rerun_check` report."""
    lines = [f"job {report['job']}"]
    for label in ("original", "rerun"):
        run = report[label]
        lines.append(
            f"  {label:<9} {run['processed_mbit_mean']:8.1f} +- {run['processed_mbit_ci95']:.1f} Mbit, "
            f"violation rate {run['violation_rate']:.4f}, {run['wall_s']:.0f} s, commit {run['commit'][:7]}"
        )
    lines.append(
        f"  retrained: difference {report['difference_mbit']:+.3f} Mbit, {report['comparison']['statement']}"
    )
    if report["reevaluation"] is not None:
        lines.append(f"  stored policy evaluated again: {report['reevaluation']['statement']}")
    return lines


def cmd_rerun(args) -> int:
    """Exit status 0 when the rerun, and the stored policy evaluated again, agree with the record under
    the comparisons its kernels allow (:mod:`mcs.core.kernels`: bitwise on the same kernels, else within the
    spread over the job's seeds, and within :data:`~mcs.core.kernels.REEVALUATION_RTOL`), else 1."""
    report = rerun_check(args.result, args.out)
    print("\n".join(rerun_lines(report)))
    checks = [report["comparison"]] + ([report["reevaluation"]] if report["reevaluation"] is not None else [])
    return 0 if all(check["agrees"] for check in checks) else 1
