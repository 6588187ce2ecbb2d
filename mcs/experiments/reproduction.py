"""Running lists of jobs: :func:`~mcs.experiments.reproduction.run_all` (here, or in a pool of worker
processes) and :func:`~mcs.experiments.reproduction.reproduce`, the resumable reproduction of the figures.

Every file is written atomically (temporary file + ``os.replace``) and the record last, so a run
killed at any point (even ``kill -9``) leaves only complete jobs, and a rerun skips every job whose
record exists. Runners that share a folder share its jobs through their claims
(:mod:`mcs.experiments.claims`).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import socket
import uuid
from collections.abc import Callable
from pathlib import Path

from tqdm.auto import tqdm

from mcs.core.atomic import write_text_atomic
from mcs.core.validation import check, check_int, number_rule
from mcs.experiments import claims
from mcs.experiments.cluster import parse_scheduler, run_jobs
from mcs.experiments.jobs import FIGURES, Job, all_jobs, sources
from mcs.experiments.provenance import git_commit
from mcs.experiments.records import read_record, record_path, write_record
from mcs.experiments.results import RUNS_DIR
from mcs.experiments.run import CHECKPOINT_EVERY_S, checkpoint_path, run_job


def _indexed(task: tuple[Callable, int, object]) -> tuple[int, object]:
    work, index, item = task
    return index, work(item)


def run_all(
    work: Callable,
    items: list,
    processes: int = 1,
    done: Callable[[object], None] = lambda result: None,
    fresh_workers: bool = False,
) -> list:
    """``[work(item) for item in items]``, here (``processes == 1``) or in ``processes`` spawned worker
    processes, in the order of ``items``; ``done(result)`` is called as each one finishes.

    ``work`` must be a module-level function (the workers import it). ``fresh_workers`` starts a new
    worker for every item, so that nothing of one item's run (memory, caches) is left for the next:
    what a timing needs."""
    check_int("processes", processes, 1)
    results: list = [None] * len(items)
    if processes == 1:
        for index, item in enumerate(items):
            results[index] = work(item)
            done(results[index])
        return results

    with mp.get_context("spawn").Pool(processes, maxtasksperchild=1 if fresh_workers else None) as pool:
        for index, result in pool.imap_unordered(_indexed, [(work, i, item) for i, item in enumerate(items)]):
            results[index] = result
            done(result)
    return results


def check_writable(out_dir: Path) -> None:
    """Write and remove a probe file, so that a read-only or full folder fails at once, with its name.
    The probe is this call's own (host, process, random part): runners that start together on one
    folder never remove each other's."""
    probe = out_dir / f".mcs-write-probe-{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    write_text_atomic(probe, "a result folder must be writable\n")
    probe.unlink(missing_ok=True)


def is_done(out_dir: Path, job: Job) -> bool:
    """A job is done when its record exists and is complete (:func:`mcs.experiments.records.read_record`)."""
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


def _run_and_write(args: tuple[Job, str, str, float]) -> str | None:
    """Claim the job, run it (a HAPPO job checkpointed in the folder every ``checkpoint_every_s``
    seconds, resumed from there) and write its record; None when another runner holds or finished it."""
    job, out_dir, commit, checkpoint_every_s = args
    if not claims.claim(out_dir, job.name):
        return None
    try:
        if is_done(Path(out_dir), job):  # finished by another runner since the list was made
            return None
        checkpoint = checkpoint_path(out_dir, job.name)
        record, curves, policy = run_job(
            job, commit, out_dir, checkpoint=checkpoint, checkpoint_every_s=checkpoint_every_s
        )
        write_record(out_dir, record, curves, policy)
        checkpoint.unlink(missing_ok=True)  # only once the record is written
    finally:
        claims.release(out_dir, job.name)
    return job.name


def _check_counts(jobs, seeds) -> None:
    check_int("jobs", jobs, 1)
    if seeds is not None:
        check_int("seeds", seeds, 1)


def _run_independent(
    todo: list[Job],
    out_dir: Path,
    commit: str,
    jobs: int,
    scheduler: str | None,
    tick: Callable,
    checkpoint_every_s: float,
    shared_folder: bool,
) -> list[str | None]:
    """The jobs of ``todo`` that read no other job's policy, on the cluster or in ``jobs`` processes."""
    work = [job for job in todo if not sources(job)]
    if scheduler is not None:
        return run_jobs(
            work,
            out_dir,
            commit,
            scheduler,
            lambda name: tick(),
            checkpoint_every_s if shared_folder else None,
        )
    return run_all(
        _run_and_write,
        [(job, str(out_dir), commit, checkpoint_every_s) for job in work],
        jobs,
        lambda name: tick(),
    )


def _run_dependent(todo: list[Job], out_dir: Path, commit: str, tick: Callable) -> tuple[list, list[str]]:
    """The jobs of ``todo`` that read other jobs' policies, here, each once all its sources have
    records; returns what ran (None for a job another runner holds) and the names still waiting."""
    done, waiting = [], []
    for job in todo:
        if sources(job):
            if all(is_done(out_dir, source) for source in sources(job)):
                done.append(_run_and_write((job, str(out_dir), commit, CHECKPOINT_EVERY_S)))
            else:
                waiting.append(job.name)
            tick()
    return done, waiting


def reproduce(
    figures: tuple[str, ...] = FIGURES,
    budget: str = "paper",
    seeds: int | None = None,
    jobs: int = 1,
    out_dir: Path | str = RUNS_DIR,
    progress: bool = True,
    methods: tuple[str, ...] | None = None,
    base: dict | None = None,
    scheduler: str | None = None,
    checkpoint_every_s: float = CHECKPOINT_EVERY_S,
    shared_folder: bool = False,
) -> list[str]:
    """Run every job of ``figures`` that has no record yet, in ``jobs`` processes.

    ``methods`` keeps only the jobs of those methods (default: all), e.g. to split a reproduction
    between machines or to rerun one method after a change to it; ``base`` (ScenarioConfig fields) runs the
    whole pipeline on another scenario (``--set`` on the command line); ``scheduler`` (``"local:N"`` or a
    ``tcp://`` address) runs the jobs on a Dask cluster instead of ``jobs`` local processes
    (:mod:`mcs.experiments.cluster`). A HAPPO job run here saves its training state in ``out_dir`` at most
    every ``checkpoint_every_s`` seconds, and a later call goes on from it
    (:func:`~mcs.experiments.run.run_job`); on a cluster it does so only with ``shared_folder`` (the workers
    see ``out_dir`` at the same path), and a job that is cut off otherwise starts again. The jobs that read
    other jobs' stored policies (:func:`mcs.experiments.sources <mcs.experiments.jobs.sources>`) run last, in
    this process, each once all its sources (:func:`~mcs.experiments.jobs.sources`) have records; the others
    wait for a later call. Returns the names of the jobs run now.
    """
    _check_counts(jobs, seeds)
    check("checkpoint_every_s", checkpoint_every_s, number_rule(0.0))
    if scheduler is not None:  # the cluster's module only when a cluster is asked for
        parse_scheduler(scheduler)  # a bad address fails before any work
    out_dir = Path(out_dir)
    planned = all_jobs(tuple(figures), budget, seeds, methods, base)
    check_writable(out_dir)
    todo = jobs_to_run(out_dir, planned)

    bar = tqdm(total=len(todo), desc=f"reproduce ({budget})", disable=not progress, unit="job")
    commit = git_commit()  # the code the workers import now
    done = _run_independent(
        todo, out_dir, commit, jobs, scheduler, bar.update, checkpoint_every_s, shared_folder
    )
    dependent, waiting = _run_dependent(todo, out_dir, commit, bar.update)
    bar.close()
    if waiting:
        print(
            f"{len(waiting)} job(s) wait for the results they read (run the command again once those "
            f"exist): {', '.join(waiting)}"
        )
    left = (done + dependent).count(None)
    if left:
        print(
            f"{left} job(s) left to another runner that holds their claim (see the .claim files in {out_dir})"
        )
    return [name for name in done + dependent if name is not None]
