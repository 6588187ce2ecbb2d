"""One job, trained (if its method learns) and evaluated: :func:`run_job`, configuration and seed in,
one result record out (its keys: :mod:`mcs.experiments`).

Each job trains on stream ``seed`` (a training seed), and its policy is scored on the budget's
validation episodes and on its test episodes, the same for every method and seed at a point
(:mod:`mcs.seeds`).

A HAPPO job given a checkpoint file saves its exact training state there (:class:`mcs.train.TrainingRun`)
at most every ``checkpoint_every_s`` seconds, and a later call with the same file goes on from it, so an
interrupted job loses at most that much training and ends with the record an uninterrupted job writes.
The rules are those of ``python -m mcs train`` (:mod:`mcs.resume`), with the commit checked as well: a
checkpoint saved by other code (another commit), damaged, or written by an earlier version of mcs is
moved aside to ``NAME.invalid`` with a line that says so, and the job starts again. SB3 PPO's jobs,
shorter, are not checkpointed (its ``learn`` cannot be continued exactly).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mcs.config import ScenarioConfig
from mcs.evaluate import MixedPolicy, RandomPolicy, batch_seeds, evaluate
from mcs.experiments.jobs import (
    ANALYSIS_METHODS,
    HAPPO_METHODS,
    MIXED_METHODS,
    TRAINING_SEEDED_METHODS,
    Budget,
    Job,
    mixed_sources,
    sources,
)
from mcs.experiments.provenance import git_commit, machine_info
from mcs.records import load_record_policy, read_record, record_path
from mcs.seeds import TEST_SEED, VALIDATION_SEED
from mcs.validation import check, number_rule

# The record's scores of a policy, in the order they are played: its test episodes ("evaluation")
# and its validation episodes.
SPLITS = {"evaluation": TEST_SEED, "validation": VALIDATION_SEED}
CHECKPOINT_EVERY_S = 600.0  # the most training an interrupted HAPPO job loses, in seconds
CHECKPOINT_SUFFIX = ".checkpoint.pt"


def checkpoint_path(out_dir: Path | str, name: str) -> Path:
    """Where the runner keeps job ``name``'s training state while the job runs."""
    return Path(out_dir) / f"{name}{CHECKPOINT_SUFFIX}"


class _Clock:
    """The wall and CPU seconds a job has spent: this process's, plus its earlier sittings' (``earlier``,
    as a checkpoint saved them)."""

    def __init__(self):
        self.start, self.cpu_start = time.perf_counter(), time.process_time()
        self.earlier = {"wall_s": 0.0, "cpu_s": 0.0}

    def spent(self) -> dict:
        return {"wall_s": self.earlier["wall_s"] + time.perf_counter() - self.start,
                "cpu_s": self.earlier["cpu_s"] + time.process_time() - self.cpu_start}


class HappoRun(NamedTuple):
    """What :func:`_train_happo` returns."""

    policy: object
    curves: dict  # name -> per-episode array
    trainer_config: dict  # the HAPPOConfig the run trained with
    resumed: int | None  # the episodes trained in earlier sittings, None when it started afresh


def _train_happo(job: Job, cfg: ScenarioConfig, spec: Budget, checkpoint: Path | None = None,
                 every_s: float = CHECKPOINT_EVERY_S, commit: str = "", clock: _Clock | None = None) -> HappoRun:
    """The HAPPO run of ``job``. With a ``checkpoint`` it resumes from the file (if ``commit`` saved it,
    :func:`mcs.resume.resume`) and saves there every ``every_s`` seconds, with what ``clock`` says the
    job has spent (the entry ``spent``)."""
    from mcs.resume import resume, train_with_checkpoints
    from mcs.train import TrainingRun

    clock = clock or _Clock()
    run = TrainingRun(job.method, cfg, episodes=spec.episodes, seed=job.seed, num_envs=spec.num_envs,
                      **dict(job.trainer))
    resumed = None
    saved = resume(run, checkpoint, commit) if checkpoint is not None else None
    if saved is not None:
        resumed = run.trainer.episodes_done
        spent = saved.get("spent") or {}
        clock.earlier = {key: float(spent.get(key, 0.0)) for key in clock.earlier}
    train_with_checkpoints(run, checkpoint, commit=commit, every_s=every_s,
                           extra=lambda: {"spent": clock.spent()})
    result = run.result()
    return HappoRun(result.policy, {k: np.asarray(v) for k, v in result.curves.items()}, result.config.to_dict(),
                    resumed)


def train_policy(job: Job, cfg: ScenarioConfig, spec: Budget):
    """The job's policy, its training curves and the trainer's configuration (None for a baseline)."""
    from mcs.heuristic import heuristic_policy

    if job.method in HAPPO_METHODS:
        run = _train_happo(job, cfg, spec)
        return run.policy, run.curves, run.trainer_config
    if job.method == "sb3-ppo":
        from mcs.sb3_baseline import train_sb3_ppo

        return train_sb3_ppo(cfg, total_env_steps=spec.episodes * cfg.num_slots, seed=job.seed,
                             **dict(job.trainer)), {}, None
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


def _mixed(job: Job, out_dir: Path | None):
    parts, entry = {}, {"kind": "mixed"}
    for role, source in mixed_sources(job).items():
        parts[role] = load_record_policy(_source_record(job, source, out_dir), out_dir)
        entry[role] = source.name
    return MixedPolicy(parts["users"], parts["uavs"]), entry


def _scores(job: Job, cfg: ScenarioConfig, spec: Budget, policy, splits: tuple[str, ...]) -> dict:
    """The policy's evaluation on each of ``splits`` (:data:`SPLITS`), each time from a fresh copy (the
    random policy's draws start again)."""
    scores = {}
    for name in splits:
        fresh = train_policy(job, cfg, spec)[0] if job.method == "random" else policy
        score = evaluate(fresh, cfg, episodes=spec.eval_episodes, seed=SPLITS[name])
        scores[name] = {k: (float(v) if isinstance(v, (int, float, np.number)) else v) for k, v in score.items()}
    return scores


def _seeds(job: Job, spec: Budget, splits: tuple[str, ...]) -> dict:
    """The streams a record used: its training seed, and the episodes of each split it played."""
    analysis = job.method in ANALYSIS_METHODS
    validation = job.method == "oracles" or (not analysis and "validation" in splits)
    test = analysis or "evaluation" in splits
    seeds = {"training": [job.seed] if job.method in TRAINING_SEEDED_METHODS else [],
             "validation": batch_seeds(VALIDATION_SEED, spec.eval_episodes, None) if validation else [],
             "test": batch_seeds(TEST_SEED, spec.eval_episodes, None) if test else []}
    if job.method == "heuristic":
        seeds["search"] = batch_seeds(VALIDATION_SEED, spec.heuristic_episodes, None)
    return seeds


def run_job(job: Job, commit: str | None = None, out_dir: Path | str | None = None,
            splits: tuple[str, ...] = tuple(SPLITS), checkpoint: Path | str | None = None,
            checkpoint_every_s: float = CHECKPOINT_EVERY_S) -> tuple[dict, dict, object]:
    """Train (if the method learns) and evaluate one job; returns ``(record, curves, policy)``.

    The policy is scored on the test episodes (``evaluation``) and on the validation episodes
    (``validation``), or on ``splits`` only (a tuning run looks at validation episodes alone). A
    mixed job reads its two source jobs' stored policies from ``out_dir`` (``policy`` is then the
    record's ``policy`` entry); an analysis job (:data:`ANALYSIS_METHODS`) evaluates no policy of its
    own and writes ``bound`` or ``oracles`` instead. ``commit`` names the code that runs (default: the
    working tree's commit now); :func:`reproduce` passes the commit of the tree its workers imported.
    A HAPPO job with a ``checkpoint`` file saves and resumes its training there (module docstring);
    a resumed job's record has ``resumed`` (the episodes trained before), and its ``wall_s`` and
    ``cpu_s`` count the earlier sittings up to their last save.
    """
    import torch

    if not splits or any(name not in SPLITS for name in splits):
        raise ValueError(f"splits must be a non-empty selection of {tuple(SPLITS)}, got {splits!r}")
    check("checkpoint_every_s", checkpoint_every_s, number_rule(0.0))
    torch.set_num_threads(1)
    cfg, spec, commit = job.config(), job.spec, commit or git_commit()
    out_dir = None if out_dir is None else Path(out_dir)
    clock = _Clock()
    curves, trainer_config, stored, resumed = {}, None, None, None
    if job.method in ANALYSIS_METHODS:
        results = _analyse(job, cfg, spec, out_dir)
    else:
        if job.method in MIXED_METHODS:
            policy, stored = _mixed(job, out_dir)
        elif job.method in HAPPO_METHODS:
            policy, curves, trainer_config, resumed = _train_happo(
                job, cfg, spec, None if checkpoint is None else Path(checkpoint), checkpoint_every_s, commit, clock)
            stored = policy
        else:
            policy, curves, trainer_config = train_policy(job, cfg, spec)
            stored = policy
        results = _scores(job, cfg, spec, policy, splits)
    record = {
        "job": job.name, "commit": commit, "config": cfg.to_dict(),
        "scenario": dict(job.scenario), "trainer": dict(job.trainer), "trainer_config": trainer_config,
        "seed": job.seed, "seeds": _seeds(job, spec, splits), "budget": spec.name,
        "budget_spec": dataclasses.asdict(spec), "method": job.method,
        # this job's processes only (cpu_s is less affected by other load)
        **{key: round(value, 3) for key, value in clock.spent().items()},
        "machine": machine_info(), **results,
    }
    if resumed is not None:
        record["resumed"] = {"episodes": resumed}
    return record, curves, stored
