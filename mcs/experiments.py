"""The paper's experiments as independent, resumable jobs (book: Modelling decisions, 'Figures and intervals').

A *job* is one (method, scenario, seed, budget): configuration and seed in, one JSON result file out.
Figures expand into jobs; jobs shared by several figures (the default scenario appears in Fig. 3-6)
run once. Result files are written atomically (temporary file + ``os.replace``), so a run killed at
any point (even ``kill -9``) leaves only complete files, and a rerun skips every job whose file exists.

Each result file has the top-level keys ``commit``, ``config``, ``seed``, ``budget``, ``method``,
``wall_s``, ``machine``, ``curves`` and ``evaluation`` (plus ``job`` and ``scenario``, the overrides
that define the job).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mcs.atomic import write_json_atomic, write_text_atomic
from mcs.config import ScenarioConfig
from mcs.machine import cpu_model
from mcs.train import PAPER_EPISODES

LEARNED_METHODS = ("ckan-happo", "cnn-happo", "mlp-happo")
BASELINE_METHODS = ("random", "heuristic", "sb3-ppo")
METHODS = LEARNED_METHODS + BASELINE_METHODS
# The KAN head against a parameter-matched MLP head: a control run, not a figure method.
CONTROL_METHODS = ("cnnmatched-happo",)
# In the order `reproduce` runs them: the curves and chapter 9's studies first, then the sweeps.
FIGURES = ("3", "4", "ablations", "5", "6")
# Chapter 9's sensitivity and design studies of CKAN-HAPPO at the default scenario: trainer
# overrides (HAPPOConfig fields) per study, beside the unchanged default.
ABLATIONS = {
    "shared-critic": {"critic": "shared"},
    "lr-x0.3": {"actor_lr_users": 3e-4, "actor_lr_uavs": 3e-5},
    "lr-x3": {"actor_lr_users": 3e-3, "actor_lr_uavs": 3e-4},
}

# Fig. 5: the number of UAVs at K = 20; Fig. 6: the UAV CPU frequency at K = 20, U = 5 (the paper's text
# for Fig. 6 swaps the two counts; book: Modelling decisions, "Figures and intervals").
FIG5_NUM_UAVS = (1, 2, 3, 4, 5, 6)
FIG6_UAV_CPU_HZ = (2e9, 4e9, 6e9, 8e9, 10e9)
DEFAULT_RESULTS_DIR = Path(__file__).resolve().parent.parent / "book" / "results"


@dataclass(frozen=True)
class Budget:
    """How much training and evaluation one job gets."""

    name: str
    episodes: int  # training episodes of every learned method (SB3 PPO gets the same env-steps)
    num_envs: int  # parallel environments during training
    eval_episodes: int  # mean-action evaluation episodes on held-out seeds
    curve_seeds: int  # seeds of Fig. 3 and Fig. 4
    point_seeds: int  # seeds of every point of Fig. 5 and Fig. 6
    heuristic_episodes: int  # training episodes per grid point of the heuristic's time-partition search
    fig5_num_uavs: tuple[int, ...] = FIG5_NUM_UAVS  # the x values of Fig. 5
    fig6_uav_cpu_hz: tuple[float, ...] = FIG6_UAV_CPU_HZ  # the x values of Fig. 6


BUDGETS = {
    # The budget the figures use: long enough for the processed-Mbit curve to flatten (see
    # `python -m mcs.bench train --report`).
    "paper": Budget("paper", episodes=PAPER_EPISODES, num_envs=32, eval_episodes=64, curve_seeds=5, point_seeds=3,
                    heuristic_episodes=64),
    # Everything shrunk so the whole pipeline runs in a test.
    "smoke": Budget("smoke", episodes=16, num_envs=8, eval_episodes=4, curve_seeds=2, point_seeds=1,
                    heuristic_episodes=4, fig5_num_uavs=(2, 5), fig6_uav_cpu_hz=(4e9, 8e9)),
}


@dataclass(frozen=True)
class Job:
    """One training-and-evaluation run, self-contained."""

    method: str
    scenario: tuple[tuple[str, object], ...]  # ScenarioConfig overrides, sorted by name
    seed: int
    budget: str
    trainer: tuple[tuple[str, object], ...] = ()  # HAPPOConfig overrides, sorted by name

    def __post_init__(self) -> None:
        if self.method not in METHODS + CONTROL_METHODS:
            raise ValueError(f"Job.method must be one of {METHODS + CONTROL_METHODS}, got {self.method!r}")
        if self.trainer and self.method not in LEARNED_METHODS + CONTROL_METHODS:
            raise ValueError(f"Job.trainer overrides need a HAPPO method, got {self.method!r}")
        if self.budget not in BUDGETS:
            raise ValueError(f"Job.budget must be one of {tuple(BUDGETS)}, got {self.budget!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"Job.seed must be a non-negative integer, got {self.seed!r}")
        self.config()  # validates the overrides

    def config(self) -> ScenarioConfig:
        return ScenarioConfig(**dict(self.scenario))

    @property
    def name(self) -> str:
        """A file-system-safe, unique, readable name."""
        pairs = self.scenario + self.trainer
        label = "-".join(f"{k}={_format_value(v)}" for k, v in pairs) or "default"
        # the digest keeps names unique when the readable label is ambiguous; without trainer overrides
        # it is the digest of the scenario alone, so names stay stable
        key = repr(self.scenario) if not self.trainer else repr((self.scenario, self.trainer))
        digest = hashlib.sha1(key.encode()).hexdigest()[:6]
        return f"{self.budget}__{self.method}__{label}__{digest}__seed{self.seed}"

    def to_dict(self) -> dict:
        return {"method": self.method, "scenario": dict(self.scenario), "trainer": dict(self.trainer),
                "seed": self.seed, "budget": self.budget}


def _format_value(value) -> str:
    if isinstance(value, float) and value >= 1e6:
        return f"{value / 1e9:g}GHz" if value >= 1e9 else f"{value:g}"
    return str(value)


def make_job(method: str, seed: int, budget: str, trainer: dict | None = None, **scenario) -> Job:
    return Job(method=method, scenario=tuple(sorted(scenario.items())), seed=seed, budget=budget,
               trainer=tuple(sorted((trainer or {}).items())))


def figure_jobs(figure: str, budget: str, seeds: int | None = None,
                methods: tuple[str, ...] = METHODS) -> list[Job]:
    """The jobs one figure needs. ``seeds`` overrides the budget's number of seeds."""
    if figure not in FIGURES:
        raise ValueError(f"figure must be one of {FIGURES}, got {figure!r}")
    spec = BUDGETS[budget]
    if figure in ("3", "4"):  # reward curves of the three HAPPO variants at the default scenario
        n = seeds or spec.curve_seeds
        return [make_job(m, s, budget) for m in LEARNED_METHODS if m in methods for s in range(n)]
    if figure == "ablations":  # chapter 9: CKAN-HAPPO variants and the matched-MLP-head control
        n = seeds or spec.point_seeds
        jobs = [make_job("ckan-happo", s, budget, trainer=overrides)
                for overrides in ABLATIONS.values() for s in range(n)]
        return jobs + [make_job(m, s, budget) for m in CONTROL_METHODS for s in range(n)]
    n = seeds or spec.point_seeds
    if figure == "5":
        points = [{"num_uavs": u} for u in spec.fig5_num_uavs]
    else:
        points = [{"uav_cpu_hz": f} for f in spec.fig6_uav_cpu_hz]
    jobs = []
    for point in points:
        # The default scenario is written with no overrides, so the jobs it shares with other figures
        # have one name.
        overrides = {k: v for k, v in point.items() if getattr(ScenarioConfig(), k) != v}
        jobs += [make_job(m, s, budget, **overrides) for m in methods for s in range(n)]
    return jobs


def all_jobs(figures: tuple[str, ...], budget: str, seeds: int | None = None,
             methods: tuple[str, ...] | None = None) -> list[Job]:
    """The union of the figures' jobs, each once, in a stable order; only ``methods``' jobs if given."""
    all_methods = METHODS + CONTROL_METHODS
    if methods is not None and (not methods or any(m not in all_methods for m in methods)):
        raise ValueError(f"methods must be a non-empty selection of {all_methods}, got {methods!r}")
    seen: dict[str, Job] = {}
    for figure in figures:
        for job in figure_jobs(figure, budget, seeds):
            if methods is None or job.method in methods:
                seen.setdefault(job.name, job)
    return list(seen.values())


# --------------------------------------------------------------------------- provenance


def git_commit() -> str:
    """The current commit, with ``-dirty`` when the working tree has uncommitted changes."""
    root = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                                text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return commit + ("-dirty" if dirty else "")


def machine_info() -> dict:
    import torch

    return {"cpu": cpu_model(), "cores": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version(), "torch": torch.__version__, "numpy": np.__version__}


def write_report(out: Path | str, data: dict, lines: list[str]) -> None:
    """A benchmark report, atomically: ``data`` after the commit and the machine (one torch thread) as
    JSON at ``out``, and the printed ``lines`` as the ``.txt`` file beside it."""
    out = Path(out)
    write_json_atomic(out, {"commit": git_commit(), "machine": {**machine_info(), "threads": 1}, **data})
    write_text_atomic(out.with_suffix(".txt"), "\n".join(lines) + "\n")


# --------------------------------------------------------------------------- running


def run_job(job: Job, commit: str | None = None) -> dict:
    """Train (if the method learns) and evaluate one job; returns the result record.

    ``commit`` names the code that runs (default: the working tree's commit now); :func:`reproduce`
    passes the commit of the tree its workers imported, which later commits do not change.
    """
    import torch

    from mcs.evaluate import RandomPolicy, evaluate
    from mcs.heuristic import heuristic_policy

    torch.set_num_threads(1)
    cfg = job.config()
    spec = BUDGETS[job.budget]
    start = time.perf_counter()
    curves: dict = {}
    trainer_config = None
    if job.method in LEARNED_METHODS + CONTROL_METHODS:
        from mcs.train import train

        result = train(job.method, cfg, episodes=spec.episodes, seed=job.seed, num_envs=spec.num_envs,
                       **dict(job.trainer))
        policy = result.policy
        curves = {k: np.asarray(v).tolist() for k, v in result.curves.items()}
        trainer_config = result.config.to_dict()
    elif job.method == "sb3-ppo":
        from mcs.sb3_baseline import train_sb3_ppo

        policy = train_sb3_ppo(cfg, total_env_steps=spec.episodes * cfg.num_slots, seed=job.seed)
    elif job.method == "heuristic":
        policy = heuristic_policy(cfg, training_episodes=spec.heuristic_episodes)
    else:
        policy = RandomPolicy(cfg, seed=job.seed)
    evaluation = evaluate(policy, cfg, episodes=spec.eval_episodes, seed=10_000 + 1000 * job.seed)
    return {
        "job": job.name,
        "commit": commit or git_commit(),
        "config": cfg.to_dict(),
        "scenario": dict(job.scenario),
        "trainer": dict(job.trainer),
        "trainer_config": trainer_config,
        "seed": job.seed,
        "budget": job.budget,
        "budget_spec": dataclasses.asdict(spec),
        "method": job.method,
        "wall_s": round(time.perf_counter() - start, 3),
        "machine": machine_info(),
        "curves": curves,
        "evaluation": {k: (float(v) if isinstance(v, (int, float, np.number)) else v)
                       for k, v in evaluation.items()},
    }


def result_path(out_dir: Path, job: Job) -> Path:
    return Path(out_dir) / f"{job.name}.json"


def is_done(out_dir: Path, job: Job) -> bool:
    """A job is done when its file exists, parses and names the job."""
    path = result_path(out_dir, job)
    try:
        return json.loads(path.read_text()).get("job") == job.name
    except (OSError, ValueError):
        return False


def _run_and_write(args: tuple[Job, str, str]) -> str:
    job, out_dir, commit = args
    write_json_atomic(result_path(Path(out_dir), job), run_job(job, commit))
    return job.name


def reproduce(figures: tuple[str, ...] = FIGURES, budget: str = "paper", seeds: int | None = None,
              jobs: int = 1, out_dir: Path | str = DEFAULT_RESULTS_DIR, progress: bool = True,
              methods: tuple[str, ...] | None = None) -> list[str]:
    """Run every job of ``figures`` that has no result file yet, in ``jobs`` processes.

    ``methods`` keeps only the jobs of those methods (default: all), e.g. to split a reproduction
    between machines or to rerun one method after a change to it. Returns the names of the jobs run now.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    if seeds is not None and (isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1):
        raise ValueError(f"seeds must be a positive integer, got {seeds!r}")
    out_dir = Path(out_dir)
    todo = [job for job in all_jobs(tuple(figures), budget, seeds, methods) if not is_done(out_dir, job)]
    from tqdm.auto import tqdm

    bar = tqdm(total=len(todo), desc=f"reproduce ({budget})", disable=not progress, unit="job")
    done: list[str] = []
    commit = git_commit()  # the code the workers import now
    work = [(job, str(out_dir), commit) for job in todo]
    if jobs == 1:
        for item in work:
            done.append(_run_and_write(item))
            bar.update()
    else:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(jobs) as pool:
            for name in pool.imap_unordered(_run_and_write, work):
                done.append(name)
                bar.update()
    bar.close()
    return done


def load_results(out_dir: Path | str = DEFAULT_RESULTS_DIR, budget: str | None = None) -> list[dict]:
    """Every result file under ``out_dir`` (optionally of one budget), sorted by job name."""
    records = []
    for path in sorted(Path(out_dir).glob("*.json")):
        try:
            record = json.loads(path.read_text())
        except ValueError as exc:
            raise ValueError(f"result file {path} is not valid JSON: {exc}") from exc
        if "job" not in record:
            continue  # other reports (benchmarks) live beside the results
        if budget is None or record["budget"] == budget:
            records.append(record)
    return records


def load_report(name: str, out_dir: Path | str = DEFAULT_RESULTS_DIR) -> dict:
    """A benchmark report beside the result files, e.g. ``load_report("bench_train.json")`` (chapters 9
    and 10 read ``bench_train.json`` and ``sb3_tuning.json``)."""
    path = Path(out_dir) / name
    if path.suffix != ".json" or not path.is_file():
        raise ValueError(f"name must be a .json report under {out_dir}, got {name!r}")
    return json.loads(path.read_text())


def compute_time(records: list[dict], workers: int = 2) -> dict:
    """What the result files cost, from their own ``wall_s``: per method and in total.

    Returns ``{"per_method": {method: {"jobs", "seconds", "mean_s"}}, "jobs", "seconds",
    "hours_on_workers"}``, where ``hours_on_workers`` is the total divided among ``workers``
    processes that are never idle: the shortest wall time the jobs can take on that many cores.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    per_method: dict[str, dict] = {}
    for record in records:
        row = per_method.setdefault(record["method"], {"jobs": 0, "seconds": 0.0})
        row["jobs"] += 1
        row["seconds"] += float(record["wall_s"])
    for row in per_method.values():
        row["mean_s"] = row["seconds"] / row["jobs"]
    total = sum(row["seconds"] for row in per_method.values())
    return {"per_method": dict(sorted(per_method.items())), "jobs": len(records), "seconds": total,
            "hours_on_workers": total / workers / 3600}


def job_from_record(record: dict) -> Job:
    """The job a result record was made by (its method, overrides, seed and budget)."""
    missing = [key for key in ("job", "method", "seed", "budget", "scenario", "trainer") if key not in record]
    if missing:
        raise ValueError(f"result record lacks the key(s) {missing}")
    job = make_job(record["method"], record["seed"], record["budget"], trainer=record["trainer"],
                   **record["scenario"])
    if job.name != record["job"]:
        raise ValueError(f"result record names job {record['job']!r}, but its fields make {job.name!r}")
    return job


RERUN_KEYS = ("processed_mbit_mean", "processed_mbit_ci95", "violation_rate")


def rerun_check(path: Path | str, out: Path | str | None = None) -> dict:
    """Rerun the job of one result file from its recorded configuration and seed, and compare.

    Returns (and writes atomically to ``out``, if given) a report with both runs' commit, machine,
    wall time and headline evaluation, ``difference_mbit`` (rerun minus original processed Mbit per
    episode), ``within_noise`` (the difference is inside the original's 95% interval over its
    evaluation episodes) and whether the evaluation and the curves are bitwise identical.
    """
    path = Path(path)
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"cannot read result file {path}: {exc}") from exc
    again = run_job(job_from_record(record))

    def summary(r: dict) -> dict:
        return {"commit": r["commit"], "machine": r["machine"], "wall_s": r["wall_s"],
                **{key: r["evaluation"][key] for key in RERUN_KEYS}}

    difference = again["evaluation"]["processed_mbit_mean"] - record["evaluation"]["processed_mbit_mean"]
    report = {
        "job": record["job"],
        "original": summary(record),
        "rerun": summary(again),
        "difference_mbit": difference,
        "within_noise": abs(difference) <= record["evaluation"]["processed_mbit_ci95"],
        "identical_evaluation": again["evaluation"] == record["evaluation"],
        "identical_curves": again["curves"] == record["curves"],
    }
    if out is not None:
        write_json_atomic(Path(out), report)
    return report


# --------------------------------------------------------------------------- command line


def add_reproduce_arguments(parser) -> None:
    """The options of ``python -m mcs reproduce``."""
    parser.add_argument("--figure", default="all", choices=FIGURES + ("all",),
                        help="which figure's jobs to run (3 and 4 share their jobs)")
    parser.add_argument("--seeds", type=int, default=None,
                        help="seeds per curve / point (default: the budget's)")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes")
    parser.add_argument("--budget", default="paper", choices=tuple(BUDGETS))
    parser.add_argument("--out", type=Path, default=DEFAULT_RESULTS_DIR, help="result folder")
    parser.add_argument("--method", action="append", choices=METHODS + CONTROL_METHODS, dest="methods",
                        help="run only this method's jobs (repeatable; default: every method)")
    parser.add_argument("--no-progress", action="store_true", help="no tqdm bar")


def cmd_reproduce(args) -> int:
    figures = FIGURES if args.figure == "all" else (args.figure,)
    methods = tuple(args.methods) if args.methods else None
    total = len(all_jobs(figures, args.budget, args.seeds, methods))
    ran = reproduce(figures, budget=args.budget, seeds=args.seeds, jobs=args.jobs, out_dir=args.out,
                    progress=not args.no_progress, methods=methods)
    print(f"{len(ran)} job(s) run, {total - len(ran)} already done; results in {args.out}")
    return 0


def add_rerun_arguments(parser) -> None:
    """The options of ``python -m mcs rerun``."""
    parser.add_argument("result", type=Path, help="a result file, e.g. book/results/paper__mlp-happo__...json")
    parser.add_argument("--out", type=Path, default=None, help="write the comparison report (JSON) here")


def cmd_rerun(args) -> int:
    """Exit status 0 when the rerun's processed Mbit lies within the original's 95% interval, else 1."""
    report = rerun_check(args.result, args.out)
    original, rerun = report["original"], report["rerun"]
    print(f"job {report['job']}")
    for label, run in (("original", original), ("rerun", rerun)):
        print(f"  {label:<9} {run['processed_mbit_mean']:8.1f} +- {run['processed_mbit_ci95']:.1f} Mbit, violation rate "
              f"{run['violation_rate']:.4f}, {run['wall_s']:.0f} s, commit {run['commit'][:7]}")
    print(f"  difference {report['difference_mbit']:+.3f} Mbit: "
          f"{'within' if report['within_noise'] else 'OUTSIDE'} the original's 95% interval; evaluation "
          f"{'bitwise identical' if report['identical_evaluation'] else 'not identical'}, curves "
          f"{'identical' if report['identical_curves'] else 'not identical'}")
    return 0 if report["within_noise"] else 1
