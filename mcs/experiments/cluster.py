"""The reproduction's jobs on a Dask cluster (book: Reproducing the book, 'On a cluster').

``python -m mcs reproduce --scheduler local:N`` starts a ``dask.distributed.LocalCluster`` of ``N``
single-threaded worker processes on this machine; ``--scheduler tcp://host:8786`` sends the jobs to a
running scheduler (one started with ``dask scheduler``, or by ``dask-jobqueue`` on a SLURM cluster).
Without the option the embedded process pool of :func:`mcs.experiments.reproduce
<mcs.experiments.reproduction.reproduce>` runs them.

A worker runs one job (:func:`mcs.experiments.run_job <mcs.experiments.run.run_job>`), writes its record,
policy and curves into a temporary folder of its own and sends the files back as bytes (:func:`job_files`);
the client writes them into the result folder atomically, the JSON record last, exactly as the local pool
does, so the folder needs no file system shared with the workers and a reproduction stays resumable. A worker
lost in the middle of a job costs only that job: the scheduler runs it again on another worker, and the client
writes the files of each job once, when its result arrives. Where the workers see the result folder
at the same path (a cluster's shared file system, ``--shared-folder``), a HAPPO job also keeps its
checkpoint there (:func:`mcs.experiments.run_job <mcs.experiments.run.run_job>`), so the worker that runs it
again goes on from where the lost one was; the client removes the checkpoint once the job's files are written.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from mcs.core.atomic import write_atomic
from mcs.experiments import claims
from mcs.experiments.records import write_record
from mcs.experiments.run import CHECKPOINT_EVERY_S, checkpoint_path, run_job


def job_files(
    job, commit: str, checkpoint: str | None = None, checkpoint_every_s: float = CHECKPOINT_EVERY_S
) -> dict[str, bytes]:
    """Run ``job`` (checkpointed in ``checkpoint`` if given) and return its files, name -> content, in
    the order to write them (the record last)."""
    record, curves, policy = run_job(
        job, commit, checkpoint=checkpoint, checkpoint_every_s=checkpoint_every_s
    )
    with tempfile.TemporaryDirectory() as folder:
        json_name = write_record(folder, record, curves, policy).name
        names = sorted(path.name for path in Path(folder).iterdir() if path.name != json_name)
        return {name: (Path(folder) / name).read_bytes() for name in names + [json_name]}


def write_files(out_dir: Path | str, files: dict[str, bytes]) -> None:
    """Write the files of :func:`job_files` into ``out_dir``, each atomically, in their order."""
    out_dir = Path(out_dir)
    for name, content in files.items():
        write_atomic(out_dir / name, lambda handle, data=content: handle.write(data), binary=True)


def parse_scheduler(scheduler: str) -> tuple[str, int | str]:
    """``("local", N)`` for ``"local:N"``, ``("address", ADDRESS)`` for ``"tcp://..."``; ValueError else."""
    if not isinstance(scheduler, str):
        raise ValueError(f"scheduler must be 'local:N' or a tcp:// address, got {scheduler!r}")
    if scheduler.startswith("local:"):
        count = scheduler.removeprefix("local:")
        if not count.isdigit() or int(count) < 1:
            raise ValueError(f"scheduler 'local:N' needs a positive number of workers N, got {scheduler!r}")
        return "local", int(count)
    if scheduler.startswith("tcp://") and len(scheduler) > len("tcp://"):
        return "address", scheduler
    raise ValueError(f"scheduler must be 'local:N' or a tcp:// address, got {scheduler!r}")


@contextmanager
def dask_client(scheduler: str) -> Iterator:
    """A ``distributed.Client`` for ``scheduler`` (:func:`parse_scheduler`), closed afterwards; a local
    cluster is started for it and shut down with it."""
    kind, where = parse_scheduler(scheduler)
    from distributed import Client, LocalCluster  # deferred: Dask is optional (pip install mcs[cluster])

    if kind == "local":
        with LocalCluster(
            n_workers=where, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster:
            with Client(cluster) as client:
                yield client
    else:
        with Client(where) as client:
            yield client


def run_jobs(
    jobs: list,
    out_dir: Path | str,
    commit: str,
    scheduler: str,
    done: Callable[[str], None] = lambda name: None,
    checkpoint_every_s: float | None = None,
) -> list[str | None]:
    """Run ``jobs`` on the cluster of ``scheduler`` and write each job's files into ``out_dir`` as its
    result arrives; ``done(name)`` is called after each. The jobs are claimed first
    (:mod:`mcs.experiments.claims`): those another runner holds are skipped. With ``checkpoint_every_s`` the
    workers, which must see ``out_dir`` at the same path, checkpoint each HAPPO job there. Returns the names
    of the jobs run, in the order they finished, and None for each job skipped."""
    from distributed import as_completed  # deferred: Dask is optional (pip install mcs[cluster])

    names, mine = [], [job for job in jobs if claims.claim(out_dir, job.name)]  # the others: another runner's
    kept = {
        job.name: None if checkpoint_every_s is None else checkpoint_path(Path(out_dir).resolve(), job.name)
        for job in mine
    }
    every_s = (
        CHECKPOINT_EVERY_S if checkpoint_every_s is None else checkpoint_every_s
    )  # unused without a file
    try:
        with dask_client(scheduler) as client:
            futures = {
                client.submit(
                    job_files,
                    job,
                    commit,
                    None if kept[job.name] is None else str(kept[job.name]),
                    every_s,
                    key=f"mcs-job-{job.name}",
                    pure=False,
                ): job
                for job in mine
            }
            for future in as_completed(futures):
                job = futures[future]
                write_files(out_dir, future.result())
                if kept[job.name] is not None:
                    kept[job.name].unlink(missing_ok=True)  # only once the record is written
                names.append(job.name)
                done(job.name)
    finally:  # every claim, written or not
        for job in mine:
            claims.release(out_dir, job.name)
    return names + [None] * (len(jobs) - len(mine))
