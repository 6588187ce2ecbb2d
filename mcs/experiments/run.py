"""One job, trained (if its method learns) and evaluated: :func:`~mcs.experiments.run.run_job`, configuration
and seed in, one result record out (its keys: :mod:`mcs.experiments`).

Each job trains on stream ``seed`` (a training seed), and its policy is scored on the budget's
validation episodes and on its test episodes, the same for every method and seed at a point
(:mod:`mcs.core.seeds`).

A HAPPO job given a checkpoint file saves its exact training state there
(:class:`mcs.agents.train.TrainingRun`) at most every ``checkpoint_every_s`` seconds, and a later call with
the same file goes on from it, so an interrupted job loses at most that much training and ends with the record
an uninterrupted job writes. The rules are those of ``python -m mcs train`` (:mod:`mcs.agents.resume`), with
the commit checked as well: a checkpoint saved by other code (another commit), damaged, or written by an
earlier version of mcs is moved aside to ``NAME.invalid`` with a line that says so, and the job starts again.
SB3 PPO's jobs, shorter, are not checkpointed (its ``learn`` cannot be continued exactly).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from mcs.core.seeds import TEST_SEED, VALIDATION_SEED
from mcs.core.validation import check, number_rule
from mcs.envs.evaluate import batch_seeds, evaluate
from mcs.experiments.jobs import Budget, Job
from mcs.experiments.methods import Method, Trained, get_method
from mcs.experiments.provenance import git_commit, machine_info
from mcs.experiments.records import load_record_policy, read_record, record_path
from mcs.model.config import ScenarioConfig

# The record's scores of a policy, in the order they are played: its test episodes ("evaluation")
# and its validation episodes.
SPLITS = {"evaluation": TEST_SEED, "validation": VALIDATION_SEED}
CHECKPOINT_EVERY_S = 600.0  # the most training an interrupted HAPPO job loses, in seconds
CHECKPOINT_SUFFIX = ".checkpoint.pt"


def checkpoint_path(out_dir: Path | str, name: str) -> Path:
    """Where the runner keeps job ``name``'s training state while the job runs."""
    return Path(out_dir) / f"{name}{CHECKPOINT_SUFFIX}"


class JobClock:
    """The wall and CPU seconds a job has spent: this process's, plus its earlier sittings' (``earlier``,
    as a checkpoint saved them)."""

    def __init__(self):
        self.start, self.cpu_start = time.perf_counter(), time.process_time()
        self.earlier = {"wall_s": 0.0, "cpu_s": 0.0}

    def spent(self) -> dict:
        return {
            "wall_s": self.earlier["wall_s"] + time.perf_counter() - self.start,
            "cpu_s": self.earlier["cpu_s"] + time.process_time() - self.cpu_start,
        }


@dataclass(frozen=True)
class JobContext:
    """What a method's ``train`` or ``analyse`` (:class:`mcs.experiments.methods.Method`) is given: the
    job, its scenario and budget, the results folder it reads other jobs' policies from, and, for a
    method that checkpoints, the file, how often to save, the running commit and the job's clock."""

    job: Job
    cfg: ScenarioConfig
    spec: Budget
    out_dir: Path | None = None
    checkpoint: Path | None = None
    checkpoint_every_s: float = CHECKPOINT_EVERY_S
    commit: str = ""
    clock: JobClock = dataclasses.field(default_factory=lambda: JobClock())

    def source_policy(self, source: Job):
        """The stored policy of job ``source``, read from ``out_dir``; ``ValueError`` naming both jobs
        when it is not there."""
        if self.out_dir is None:
            raise ValueError(f"job {self.job.name} reads stored policies: give the results folder out_dir")
        path = record_path(self.out_dir, source.name)
        if not path.is_file():
            raise ValueError(f"job {self.job.name} needs the result of job {source.name} in {self.out_dir}")
        return load_record_policy(read_record(path), self.out_dir)


def _scores(method: Method, context: JobContext, policy, splits: tuple[str, ...]) -> dict:
    """The policy's evaluation on each of ``splits`` (:data:`SPLITS`), made anew before each split where
    the method asks for it (the random policy's draws start again)."""
    scores = {}
    for name in splits:
        fresh = method.train(context).policy if method.fresh_per_split else policy
        score = evaluate(fresh, context.cfg, episodes=context.spec.eval_episodes, seed=SPLITS[name])
        scores[name] = {
            k: (float(v) if isinstance(v, (int, float, np.number)) else v) for k, v in score.items()
        }
    return scores


def _seeds(method: Method, job: Job, spec: Budget, splits: tuple[str, ...]) -> dict:
    """The streams a record used: its training seed, the episodes of each split it played (an analysis:
    the test episodes) and the method's own (:attr:`Method.extra_seeds`)."""
    validation = not method.is_analysis and "validation" in splits
    test = method.is_analysis or "evaluation" in splits
    seeds = {
        "training": [job.seed] if method.seeded else [],
        "validation": batch_seeds(VALIDATION_SEED, spec.eval_episodes, None) if validation else [],
        "test": batch_seeds(TEST_SEED, spec.eval_episodes, None) if test else [],
    }
    if method.extra_seeds is not None:
        seeds.update(method.extra_seeds(job, spec))
    return seeds


def run_job(
    job: Job,
    commit: str | None = None,
    out_dir: Path | str | None = None,
    splits: tuple[str, ...] = tuple(SPLITS),
    checkpoint: Path | str | None = None,
    checkpoint_every_s: float = CHECKPOINT_EVERY_S,
) -> tuple[dict, dict, object]:
    """Train (if the method learns) and evaluate one job; returns ``(record, curves, policy)``.

    The policy is scored on the test episodes (``evaluation``) and on the validation episodes
    (``validation``), or on ``splits`` only (a tuning run looks at validation episodes alone). A
    mixed job reads its two source jobs' stored policies from ``out_dir`` (``policy`` is then the
    record's ``policy`` entry); an analysis job (:attr:`Method.analyse
    <mcs.experiments.methods.Method.analyse>`) evaluates no policy of its own and writes its entries
    (``bound``, ``oracles``) instead. What a job of each method does is the method's
    (:mod:`mcs.experiments.methods`). ``commit`` names the code that runs (default: the working tree's commit
    now); :func:`~mcs.experiments.reproduction.reproduce` passes the commit of the tree its workers imported.
    A HAPPO job with a ``checkpoint`` file saves and resumes its training there (module docstring); a resumed
    job's record has ``resumed`` (the episodes trained before), and its ``wall_s`` and ``cpu_s`` count the
    earlier sittings up to their last save.
    """
    if not splits or any(name not in SPLITS for name in splits):
        raise ValueError(f"splits must be a non-empty selection of {tuple(SPLITS)}, got {splits!r}")
    check("checkpoint_every_s", checkpoint_every_s, number_rule(0.0))
    torch.set_num_threads(1)
    method = get_method(job.method)
    cfg, spec, commit = job.config(), job.spec, commit or git_commit()
    context = JobContext(
        job,
        cfg,
        spec,
        None if out_dir is None else Path(out_dir),
        None if checkpoint is None else Path(checkpoint),
        checkpoint_every_s,
        commit,
    )
    trained = Trained(None)
    if method.is_analysis:
        results = method.analyse(context)
    else:
        trained = method.train(context)
        results = _scores(method, context, trained.policy, splits)
    record = {
        "job": job.name,
        "commit": commit,
        "config": cfg.to_dict(),
        "scenario": dict(job.scenario),
        "trainer": dict(job.trainer),
        "trainer_config": trained.trainer_config,
        "seed": job.seed,
        "seeds": _seeds(method, job, spec, splits),
        "budget": spec.name,
        "budget_spec": dataclasses.asdict(spec),
        "method": job.method,
        # this job's processes only (cpu_s is less affected by other load)
        **{key: round(value, 3) for key, value in context.clock.spent().items()},
        "machine": machine_info(),
        **results,
    }
    if trained.resumed is not None:
        record["resumed"] = {"episodes": trained.resumed}
    return record, trained.curves, trained.policy if trained.stored is None else trained.stored
