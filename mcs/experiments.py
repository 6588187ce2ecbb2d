"""The paper's experiments as independent, resumable jobs (book: Modelling decisions, 'Figures and intervals').

A *job* is one (method, scenario, seed, budget): configuration and seed in, one result record out,
with the trained policy and the training curves beside it (:mod:`mcs.records`). Figures expand into
jobs; jobs shared by several figures (the default scenario appears in Fig. 3-6) run once. Every file
is written atomically (temporary file + ``os.replace``) and the record last, so a run killed at any
point (even ``kill -9``) leaves only complete jobs, and a rerun skips every job whose record exists.

Each job trains on stream ``seed`` (a training seed), and its policy is scored on the budget's
validation episodes and on its test episodes, the same for every method and seed at a point
(:mod:`mcs.seeds`). A record has the keys ``job``, ``commit``, ``config``, ``scenario``, ``trainer``,
``trainer_config``, ``seed``, ``seeds`` (``training``, ``validation``, ``test``), ``budget``,
``budget_spec``, ``method``, ``wall_s`` and ``cpu_s`` (the job's wall and CPU seconds), ``machine``,
``policy``, ``validation`` and ``evaluation`` (the test episodes), and ``curves_file`` for a method
that trains. An analysis job (the upper bound of
a point's test episodes, the oracles on stored policies' UAV trajectories) has ``bound`` or ``oracles``
instead of ``policy``, ``validation`` and ``evaluation``.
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

from mcs import claims, records
from mcs.atomic import write_json_atomic, write_text_atomic
from mcs.config import ScenarioConfig
from mcs.machine import cpu_model
from mcs.records import load_record_policy, read_record, record_path, write_record
from mcs.seeds import TEST_SEED, VALIDATION_SEED, batch_seeds, check_seeds
from mcs.train import PAPER_EPISODES

LEARNED_METHODS = ("ckan-happo", "cnn-happo", "mlp-happo")
BASELINE_METHODS = ("random", "heuristic", "sb3-ppo")
METHODS = LEARNED_METHODS + BASELINE_METHODS
# The KAN head against a parameter-matched MLP head: a control run, not a figure method.
CONTROL_METHODS = ("cnnmatched-happo",)
# Mixed at evaluation, no training: (users' policy, UAVs' policy), each the stored policy of that
# method's job with the same seed at the same point.
MIXED_METHODS = {
    "ckan-users+heuristic-uavs": ("ckan-happo", "heuristic"),
    "heuristic-users+ckan-uavs": ("heuristic", "ckan-happo"),
}
# How far from optimal (chapter 11), computed from the episodes and the stored policies, no training:
# the upper bound of every test episode at a point (seed 0 only: it depends on no seed), and the
# oracles on the UAV trajectories of each of ORACLE_SOURCES' stored policies of the same seed.
ANALYSIS_METHODS = ("upper-bound", "oracles")
ORACLE_SOURCES = ("heuristic",) + LEARNED_METHODS
ALL_METHODS = METHODS + CONTROL_METHODS + tuple(MIXED_METHODS) + ANALYSIS_METHODS
# jobs that read other jobs' stored policies: `reproduce` runs them after the others
DEPENDENT_METHODS = tuple(MIXED_METHODS) + ("oracles",)
# In the order `reproduce` runs them: the curves and chapter 9's studies first, then the sweeps.
FIGURES = ("3", "4", "ablations", "5", "6", "optimality")
# Chapter 9's sensitivity and design studies of CKAN-HAPPO at the default scenario: trainer
# overrides (HAPPOConfig fields) per study, beside the unchanged default.
ABLATIONS = {
    "shared-critic": {"critic": "shared"},
    "lr-x0.3": {"actor_lr_users": 3e-4, "actor_lr_uavs": 3e-5},
    "lr-x3": {"actor_lr_users": 3e-3, "actor_lr_uavs": 3e-4},
    # HAPPO's premise: no sequential correction (M = 1, simultaneous updates) ...
    "no-sequential-correction": {"sequential_correction": False},
    # ... and every user its own network and its own block (the paper's "each agent its own actor").
    "separate-user-actors": {"share_actor_types": ()},
}

# Fig. 5: the number of UAVs at K = 20; Fig. 6: the UAV CPU frequency at K = 20, U = 5 (the paper's text
# for Fig. 6 swaps the two counts; book: Modelling decisions, "Figures and intervals").
FIG5_NUM_UAVS = (1, 2, 3, 4, 5, 6)
FIG6_UAV_CPU_HZ = (2e9, 4e9, 6e9, 8e9, 10e9)
DEFAULT_RESULTS_DIR = Path(__file__).resolve().parent.parent / "book" / "results"
RUNS_DIR = DEFAULT_RESULTS_DIR / "runs"  # the records of `python -m mcs reproduce`, with their policies


@dataclass(frozen=True)
class Budget:
    """How much training and evaluation one job gets."""

    name: str
    episodes: int  # training episodes of every learned method (SB3 PPO gets the same env-steps)
    num_envs: int  # parallel environments during training
    eval_episodes: int  # mean-action evaluation episodes, on the validation and on the test streams
    curve_seeds: int  # seeds of Fig. 3 and Fig. 4
    point_seeds: int  # seeds of every point of Fig. 5 and Fig. 6
    heuristic_episodes: int  # validation episodes per grid point of the heuristic's time-partition search
    fig5_num_uavs: tuple[int, ...] = FIG5_NUM_UAVS  # the x values of Fig. 5
    fig6_uav_cpu_hz: tuple[float, ...] = FIG6_UAV_CPU_HZ  # the x values of Fig. 6


BUDGETS = {
    # The budget the figures use: long enough for the processed-Mbit curve to flatten (see
    # `python -m benchmarks.bench train --report`).
    "paper": Budget("paper", episodes=PAPER_EPISODES, num_envs=32, eval_episodes=64, curve_seeds=5, point_seeds=5,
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
        if self.method not in ALL_METHODS:
            raise ValueError(f"Job.method must be one of {ALL_METHODS}, got {self.method!r}")
        if self.trainer and self.method not in LEARNED_METHODS + CONTROL_METHODS:
            raise ValueError(f"Job.trainer overrides need a HAPPO method, got {self.method!r}")
        if self.budget not in BUDGETS:
            raise ValueError(f"Job.budget must be one of {tuple(BUDGETS)}, got {self.budget!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"Job.seed must be a non-negative integer, got {self.seed!r}")
        check_seeds("training", [self.seed])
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
    if isinstance(value, tuple):
        return "+".join(map(str, value)) or "none"
    if isinstance(value, float) and value >= 1e6:
        return f"{value / 1e9:g}GHz" if value >= 1e9 else f"{value:g}"
    return str(value)


def make_job(method: str, seed: int, budget: str, trainer: dict | None = None, **scenario) -> Job:
    """A job; list values (as JSON gives them back) become tuples, so a record's fields remake its name."""
    def frozen(items):
        return tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in items))

    return Job(method=method, scenario=frozen(scenario.items()), seed=seed, budget=budget,
               trainer=frozen((trainer or {}).items()))


def figure_jobs(figure: str, budget: str, seeds: int | None = None,
                methods: tuple[str, ...] = METHODS, base: dict | None = None) -> list[Job]:
    """The jobs one figure needs. ``seeds`` overrides the budget's number of seeds; ``base`` (ScenarioConfig
    fields) changes the scenario every job starts from (a sweep still sets its own parameter)."""
    if figure not in FIGURES:
        raise ValueError(f"figure must be one of {FIGURES}, got {figure!r}")
    spec = BUDGETS[budget]
    start = scenario_overrides(base or {})
    if figure in ("3", "4"):  # reward curves of the three HAPPO variants at the default scenario
        n = seeds or spec.curve_seeds
        return [make_job(m, s, budget, **start) for m in LEARNED_METHODS if m in methods for s in range(n)]
    if figure == "ablations":  # CKAN-HAPPO variants, the matched-MLP-head control and the mixed policies
        n = seeds or spec.point_seeds
        jobs = [make_job("ckan-happo", s, budget, trainer=overrides, **start)
                for overrides in ABLATIONS.values() for s in range(n)]
        jobs += [make_job(m, s, budget, **start) for m in CONTROL_METHODS for s in range(n)]
        sources = sorted({m for pair in MIXED_METHODS.values() for m in pair})  # what the mixed ones load
        return jobs + [make_job(m, s, budget, **start) for m in sources + list(MIXED_METHODS) for s in range(n)]
    n = seeds or spec.point_seeds
    if figure == "optimality":  # the bound at every point of Fig. 5 and 6, the oracles at the default one
        bounds = [make_job("upper-bound", 0, budget, **point) for point in sweep_points(spec, base=base)]
        oracles = [make_job(m, s, budget, **start) for m in ORACLE_SOURCES + ("oracles",) for s in range(n)]
        return bounds + oracles
    jobs = []
    for point in sweep_points(spec, figure, base):
        jobs += [make_job(m, s, budget, **point) for m in methods for s in range(n)]
    return jobs


def scenario_overrides(values: dict) -> dict:
    """``values`` without the entries equal to the paper's scenario: a job at the default scenario is
    written with no overrides, so the jobs it shares with other figures have one name. Unknown fields
    raise ``ValueError``."""
    default = ScenarioConfig()
    unknown = sorted(set(values) - {f.name for f in dataclasses.fields(ScenarioConfig)})
    if unknown:
        raise ValueError(f"not ScenarioConfig fields: {unknown}")
    return {k: v for k, v in values.items() if getattr(default, k) != v}


def sweep_points(spec: Budget, figure: str | None = None, base: dict | None = None) -> list[dict]:
    """The scenario overrides of the points of Fig. 5, of Fig. 6, or (``None``) of both, each once,
    starting from ``base`` (:func:`scenario_overrides`)."""
    points = []
    if figure in ("5", None):
        points += [{"num_uavs": u} for u in spec.fig5_num_uavs]
    if figure in ("6", None):
        points += [{"uav_cpu_hz": f} for f in spec.fig6_uav_cpu_hz]
    unique = []
    for point in points:
        overrides = scenario_overrides({**(base or {}), **point})
        if overrides not in unique:
            unique.append(overrides)
    return unique


def all_jobs(figures: tuple[str, ...], budget: str, seeds: int | None = None,
             methods: tuple[str, ...] | None = None, base: dict | None = None) -> list[Job]:
    """The union of the figures' jobs, each once, in a stable order (the default scenario's first, the
    jobs that load other jobs' policies last); only ``methods``' jobs if given; every job starting
    from the scenario ``base`` (:func:`figure_jobs`)."""
    if methods is not None and (not methods or any(m not in ALL_METHODS for m in methods)):
        raise ValueError(f"methods must be a non-empty selection of {ALL_METHODS}, got {methods!r}")
    start = scenario_overrides(base or {})
    seen: dict[str, Job] = {}
    for figure in figures:
        for job in figure_jobs(figure, budget, seeds, base=base):
            if methods is None or job.method in methods:
                seen.setdefault(job.name, job)
    return sorted(seen.values(), key=lambda job: (job.method in DEPENDENT_METHODS, dict(job.scenario) != start))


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


def _train(job: Job, cfg: ScenarioConfig, spec: Budget):
    """The job's policy, its training curves and the trainer's configuration (None for a baseline)."""
    from mcs.evaluate import RandomPolicy
    from mcs.heuristic import heuristic_policy

    if job.method in LEARNED_METHODS + CONTROL_METHODS:
        from mcs.train import train

        result = train(job.method, cfg, episodes=spec.episodes, seed=job.seed, num_envs=spec.num_envs,
                       **dict(job.trainer))
        return result.policy, {k: np.asarray(v) for k, v in result.curves.items()}, result.config.to_dict()
    if job.method == "sb3-ppo":
        from mcs.sb3_baseline import train_sb3_ppo

        return train_sb3_ppo(cfg, total_env_steps=spec.episodes * cfg.num_slots, seed=job.seed), {}, None
    if job.method == "heuristic":  # the partition is searched on the validation episodes
        return heuristic_policy(cfg, search_episodes=spec.heuristic_episodes, search_seed=VALIDATION_SEED), {}, None
    return RandomPolicy(cfg, seed=job.seed), {}, None


def _analyse(job: Job, cfg: ScenarioConfig, spec: Budget, out_dir: Path | None) -> dict:
    """The record entries of an analysis job: ``bound`` (:func:`mcs.bounds.upper_bounds` on the test
    episodes) or ``oracles`` (:func:`mcs.oracles.oracles` per source method, fitted on the validation
    episodes, scored on the test episodes)."""
    if job.method == "upper-bound":
        from mcs.bounds import upper_bounds

        return {"bound": upper_bounds(cfg, spec.eval_episodes, TEST_SEED)}
    from mcs.oracles import oracles

    found = {}
    for source in sources(job):
        policy = load_record_policy(_source_record(job, source, out_dir), out_dir)
        found[source.method] = oracles(policy, cfg, VALIDATION_SEED, TEST_SEED, spec.eval_episodes)
    return {"oracles": found}


def _source_record(job: Job, source: Job, out_dir: Path | None) -> dict:
    """The record of ``source`` in ``out_dir``, which ``job`` reads; ValueError naming both if missing."""
    if out_dir is None:
        raise ValueError(f"job {job.name} reads stored policies: give the results folder out_dir")
    path = record_path(out_dir, source.name)
    if not path.is_file():
        raise ValueError(f"job {job.name} needs the result of job {source.name} in {out_dir}")
    return read_record(path)


def sources(job: Job) -> list[Job]:
    """The jobs whose stored policies ``job`` reads (none for a job that trains or evaluates its own)."""
    scenario = dict(job.scenario)
    if job.method in MIXED_METHODS:
        return list(mixed_sources(job).values())
    if job.method == "oracles":
        return [make_job(m, job.seed, job.budget, **scenario) for m in ORACLE_SOURCES]
    return []


def mixed_sources(job: Job) -> dict[str, Job]:
    """The jobs whose stored policies a mixed job combines: ``{"users": job, "uavs": job}``."""
    users, uavs = MIXED_METHODS[job.method]
    scenario = dict(job.scenario)
    return {"users": make_job(users, job.seed, job.budget, **scenario),
            "uavs": make_job(uavs, job.seed, job.budget, **scenario)}


def _mixed(job: Job, out_dir: Path | None):
    from mcs.evaluate import MixedPolicy

    parts, entry = {}, {"kind": "mixed"}
    for role, source in mixed_sources(job).items():
        parts[role] = load_record_policy(_source_record(job, source, out_dir), out_dir)
        entry[role] = source.name
    return MixedPolicy(parts["users"], parts["uavs"]), entry


def run_job(job: Job, commit: str | None = None, out_dir: Path | str | None = None) -> tuple[dict, dict, object]:
    """Train (if the method learns) and evaluate one job; returns ``(record, curves, policy)``.

    The policy is scored on the validation episodes (``validation``) and on the test episodes
    (``evaluation``), each time from a fresh copy (the random policy's draws start again). A mixed job
    reads its two source jobs' stored policies from ``out_dir`` (``policy`` is then the record's
    ``policy`` entry); an analysis job (:data:`ANALYSIS_METHODS`) evaluates no policy of its own and
    writes ``bound`` or ``oracles`` instead. ``commit`` names the code that runs (default: the working
    tree's commit now); :func:`reproduce` passes the commit of the tree its workers imported, which
    later commits do not change.
    """
    import torch

    from mcs.evaluate import evaluate

    torch.set_num_threads(1)
    cfg = job.config()
    spec = BUDGETS[job.budget]
    out_dir = None if out_dir is None else Path(out_dir)
    start, cpu_start = time.perf_counter(), time.process_time()
    curves, trainer_config, stored, results = {}, None, None, {}
    if job.method in ANALYSIS_METHODS:
        results = _analyse(job, cfg, spec, out_dir)
    else:
        if job.method in MIXED_METHODS:
            policy, stored = _mixed(job, out_dir)
        else:
            policy, curves, trainer_config = _train(job, cfg, spec)
            stored = policy

        def fresh():
            return _train(job, cfg, spec)[0] if job.method == "random" else policy

        for name, first in (("evaluation", TEST_SEED), ("validation", VALIDATION_SEED)):
            score = evaluate(fresh(), cfg, episodes=spec.eval_episodes, seed=first)
            results[name] = {k: (float(v) if isinstance(v, (int, float, np.number)) else v) for k, v in score.items()}
    trains = job.method in LEARNED_METHODS + CONTROL_METHODS + ("sb3-ppo",) + tuple(MIXED_METHODS) + ("oracles",)
    uses_validation = job.method not in ("upper-bound",)
    seeds = {"training": [job.seed] if trains else [],
             "validation": batch_seeds(VALIDATION_SEED, spec.eval_episodes, None) if uses_validation else [],
             "test": batch_seeds(TEST_SEED, spec.eval_episodes, None)}
    if job.method == "heuristic":
        seeds["search"] = batch_seeds(VALIDATION_SEED, spec.heuristic_episodes, None)
    record = {
        "job": job.name,
        "commit": commit or git_commit(),
        "config": cfg.to_dict(),
        "scenario": dict(job.scenario),
        "trainer": dict(job.trainer),
        "trainer_config": trainer_config,
        "seed": job.seed,
        "seeds": seeds,
        "budget": job.budget,
        "budget_spec": dataclasses.asdict(spec),
        "method": job.method,
        "wall_s": round(time.perf_counter() - start, 3),
        "cpu_s": round(time.process_time() - cpu_start, 3),  # this process only: less affected by other load
        "machine": machine_info(),
        **results,
    }
    return record, curves, stored


def is_done(out_dir: Path, job: Job) -> bool:
    """A job is done when its record exists and is complete (:func:`mcs.records.read_record`)."""
    path = record_path(out_dir, job.name)
    if not path.is_file():
        return False
    try:
        read_record(path)
    except (OSError, ValueError):
        return False
    return True


def jobs_to_run(out_dir: Path, jobs: list[Job]) -> list[Job]:
    """The jobs of ``jobs`` without a complete record in ``out_dir``, each record read once. An
    incomplete record is moved aside, to ``NAME.json.invalid``, with a printed line that names it and
    its first problem, and its job is among those returned."""
    todo = []
    for job in jobs:
        path = record_path(out_dir, job.name)
        if path.is_file():
            try:
                read_record(path)
                continue
            except (OSError, ValueError) as exc:
                target = path.with_name(path.name + ".invalid")
                os.replace(path, target)
                print(f"{exc}; moved aside to {target.name}, and its job runs again")
        todo.append(job)
    return todo


def _run_and_write(args: tuple[Job, str, str]) -> str | None:
    """Claim the job, run it and write its record; None when another runner holds or finished it."""
    job, out_dir, commit = args
    if not claims.claim(out_dir, job.name):
        return None
    try:
        if is_done(Path(out_dir), job):  # finished by another runner since the list was made
            return None
        record, curves, policy = run_job(job, commit, out_dir)
        write_record(out_dir, record, curves, policy)
    finally:
        claims.release(out_dir, job.name)
    return job.name


def reproduce(figures: tuple[str, ...] = FIGURES, budget: str = "paper", seeds: int | None = None,
              jobs: int = 1, out_dir: Path | str = RUNS_DIR, progress: bool = True,
              methods: tuple[str, ...] | None = None, base: dict | None = None,
              scheduler: str | None = None) -> list[str]:
    """Run every job of ``figures`` that has no record yet, in ``jobs`` processes.

    ``methods`` keeps only the jobs of those methods (default: all), e.g. to split a reproduction
    between machines or to rerun one method after a change to it; ``base`` (ScenarioConfig fields) runs the
    whole pipeline on another scenario (``--set`` on the command line); ``scheduler`` (``"local:N"`` or a
    ``tcp://`` address) runs the jobs on a Dask cluster instead of ``jobs`` local processes
    (:mod:`mcs.cluster`). The jobs that read other jobs' stored policies (:data:`DEPENDENT_METHODS`)
    run last, in this process, each once all its sources (:func:`sources`) have records; the others
    wait for a later call. Returns the names of the jobs run now.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    if seeds is not None and (isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1):
        raise ValueError(f"seeds must be a positive integer, got {seeds!r}")
    from mcs import cluster

    if scheduler is not None:
        cluster.parse_scheduler(scheduler)  # a bad address fails before any work
    out_dir = Path(out_dir)
    planned = all_jobs(tuple(figures), budget, seeds, methods, base)
    probe = out_dir / ".mcs-write-probe"
    write_text_atomic(probe, "a result folder must be writable\n")  # a read-only or full folder fails here, at once
    probe.unlink()
    todo = jobs_to_run(out_dir, planned)
    from tqdm.auto import tqdm

    bar = tqdm(total=len(todo), desc=f"reproduce ({budget})", disable=not progress, unit="job")
    done: list[str] = []
    commit = git_commit()  # the code the workers import now
    work = [(job, str(out_dir), commit) for job in todo if job.method not in DEPENDENT_METHODS]
    if scheduler is not None:
        done += cluster.run_jobs([job for job, _, _ in work], out_dir, commit, scheduler, lambda name: bar.update())
    elif jobs == 1:
        for item in work:
            done.append(_run_and_write(item))
            bar.update()
    else:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(jobs) as pool:
            for name in pool.imap_unordered(_run_and_write, work):
                done.append(name)
                bar.update()
    waiting = []
    for job in todo:
        if job.method in DEPENDENT_METHODS:
            if all(is_done(out_dir, source) for source in sources(job)):
                done.append(_run_and_write((job, str(out_dir), commit)))
            else:
                waiting.append(job.name)
            bar.update()
    bar.close()
    if waiting:
        print(f"{len(waiting)} job(s) wait for the results they read (run the command again once those "
              f"exist): {', '.join(waiting)}")
    left = done.count(None)
    if left:
        print(f"{left} job(s) left to another runner that holds their claim (see the .claim files in {out_dir})")
    return [name for name in done if name is not None]


def load_results(out_dir: Path | str = RUNS_DIR, budget: str | None = None) -> list[dict]:
    """Every result record under ``out_dir`` (optionally of one budget), sorted by job name, with
    its curves (:func:`mcs.records.load_results`)."""
    return records.load_results(out_dir, budget)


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


PARTS = {"3": "Fig. 3 and Fig. 4 (the curve runs)", "ablations": "the studies of chapters 9 and 11",
         "5": "Fig. 5 (the number of UAVs)", "6": "Fig. 6 (the UAV CPU frequency)",
         "optimality": "the bounds and the oracles"}  # the parts of the job list, in FIGURES order


def cost_by_part(records: list[dict], budget: str = "paper") -> dict[str, dict]:
    """What each part of the job list (:data:`PARTS`) has cost so far, from the records' ``wall_s``:
    per part the jobs ``planned``, the jobs ``done`` (with a record in ``records``) and their
    ``seconds``. A job that several parts need (the default scenario is a point of Fig. 5 and of
    Fig. 6) counts in the first part that needs it, so the parts add up to the whole job list."""
    wall = {r["job"]: float(r["wall_s"]) for r in records}
    claimed: set[str] = set()
    parts = {}
    for figure in PARTS:
        jobs = [job for job in figure_jobs(figure, budget) if job.name not in claimed]
        claimed |= {job.name for job in jobs}
        parts[figure] = {"planned": len(jobs), "done": sum(job.name in wall for job in jobs),
                         "seconds": sum(wall.get(job.name, 0.0) for job in jobs)}
    return parts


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
        record = read_record(path)
    except OSError as exc:
        raise ValueError(f"cannot read result file {path}: {exc}") from exc
    again, curves, _ = run_job(job_from_record(record), out_dir=path.parent)
    stored_curves = record.get("curves", {})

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
        "identical_curves": curves.keys() == stored_curves.keys() and all(  # stored as float32
            np.array_equal(np.asarray(curves[k], dtype=np.float32), stored_curves[k]) for k in curves),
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
    parser.add_argument("--out", type=Path, default=RUNS_DIR, help="result folder")
    parser.add_argument("--method", action="append", choices=ALL_METHODS, dest="methods",
                        help="run only this method's jobs (repeatable; default: every method)")
    parser.add_argument("--no-progress", action="store_true", help="no tqdm bar")
    parser.add_argument("--scheduler", default=None, metavar="local:N|tcp://HOST:PORT",
                        help="run the jobs on a Dask cluster: a LocalCluster of N workers, or a running "
                             "dask scheduler (default: --jobs local processes)")
    parser.add_argument("--set", action="append", metavar="KEY=VALUE", dest="scenario",
                        help="start every job from this ScenarioConfig change (repeatable; use your own --out)")


def cmd_reproduce(args) -> int:
    from mcs.__main__ import parse_scenario

    figures = FIGURES if args.figure == "all" else (args.figure,)
    methods = tuple(args.methods) if args.methods else None
    base = parse_scenario(args.scenario or [])
    total = len(all_jobs(figures, args.budget, args.seeds, methods, base))
    ran = reproduce(figures, budget=args.budget, seeds=args.seeds, jobs=args.jobs, out_dir=args.out,
                    progress=not args.no_progress, methods=methods, base=base, scheduler=args.scheduler)
    done = sum(is_done(args.out, job) for job in all_jobs(figures, args.budget, args.seeds, methods, base))
    print(f"{len(ran)} job(s) run, {done - len(ran)} already done, {total - done} still to run; results in {args.out}")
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
