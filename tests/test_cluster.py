"""The reproduction on a Dask cluster (``python -m mcs reproduce --scheduler ...``): the records of the
local pool, bad addresses refused, a worker killed in the middle of a sweep costs only its job, and
with a shared folder the next worker goes on from the lost one's checkpoint."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mcs.experiments import all_jobs, is_done, load_results, reproduce, run_job
from mcs.experiments.cluster import parse_scheduler
from mcs.experiments.run import checkpoint_path

DASK = Path(sys.executable).parent / "dask"
SMOKE = {"figures": ("3",), "budget": "smoke", "progress": False}  # the HAPPO variants, 2 seeds, 16 episodes


def _by_job(folder) -> dict[str, dict]:
    return {record["job"]: record for record in load_results(folder)}


@pytest.mark.slow
def test_a_local_cluster_writes_the_records_of_the_local_pool(tmp_path):
    local = reproduce(out_dir=tmp_path / "local", **SMOKE)
    on_dask = reproduce(out_dir=tmp_path / "dask", scheduler="local:2", **SMOKE)
    assert sorted(on_dask) == sorted(local) and len(local) == 6
    ours, theirs = _by_job(tmp_path / "dask"), _by_job(tmp_path / "local")
    for name, record in ours.items():
        assert record["evaluation"] == theirs[name]["evaluation"]
        assert record["validation"] == theirs[name]["validation"]
        for key, curve in record["curves"].items():
            np.testing.assert_array_equal(curve, theirs[name]["curves"][key])
    assert sorted(os.listdir(tmp_path / "dask")) == sorted(
        os.listdir(tmp_path / "local")
    )  # no temporary file left
    assert (
        reproduce(out_dir=tmp_path / "dask", scheduler="local:2", **SMOKE) == []
    )  # resumes: nothing left to run


@pytest.mark.parametrize("bad", ["local:0", "local:two", "localhost:8786", "tcp://", None])
def test_a_bad_scheduler_is_refused_before_any_work(bad, tmp_path):
    with pytest.raises(ValueError, match="scheduler"):
        parse_scheduler(bad)
    if bad is not None:
        with pytest.raises(ValueError, match="scheduler"):
            reproduce(out_dir=tmp_path, scheduler=bad, **SMOKE)
        assert not tmp_path.exists() or not any(tmp_path.iterdir())


def _start(args, log: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [str(DASK), *args], stdout=log.open("w"), stderr=subprocess.STDOUT, start_new_session=True
    )


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=30)


@pytest.mark.slow
def test_a_worker_killed_mid_sweep_costs_only_its_job(tmp_path):
    """A real ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1; one worker (with its
    nanny) is killed with SIGKILL once the first record is written. The sweep still completes: every job
    once, nothing lost, no temporary file left behind."""
    scheduler_file, out = tmp_path / "scheduler.json", tmp_path / "out"
    processes = [
        _start(
            [
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(scheduler_file),
            ],
            tmp_path / "scheduler.log",
        )
    ]
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(scheduler_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for i in range(2):
            processes.append(
                _start(
                    [
                        "worker",
                        "--scheduler-file",
                        str(scheduler_file),
                        "--nthreads",
                        "1",
                        "--nworkers",
                        "1",
                        "--no-dashboard",
                    ],
                    tmp_path / f"worker{i}.log",
                )
            )
        sweep = subprocess.Popen(
            [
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
                "--scheduler",
                address,
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        deadline = time.monotonic() + 300
        while not list(out.glob("*.json")) and sweep.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        written = len(list(out.glob("*.json")))
        _stop(processes[1])  # the first worker, mid-sweep
        output, _ = sweep.communicate(timeout=600)
        assert sweep.returncode == 0, output[-3000:]
    finally:
        for process in processes:
            _stop(process)
    jobs = all_jobs(("5",), "smoke")
    assert 1 <= written < len(jobs)  # the worker died with work left to do
    assert all(is_done(out, job) for job in jobs), output[-3000:]
    names = sorted(path.name for path in out.iterdir())
    assert len([n for n in names if n.endswith(".json")]) == len(jobs)
    assert not [n for n in names if n.startswith(".")], names  # no temporary file of a lost write
    assert f"{len(jobs)} job(s) run, 0 already done, 0 still to run" in output


@pytest.mark.slow
def test_a_cluster_run_and_a_local_run_on_one_folder_run_every_job_once(tmp_path):
    """Two terminals: one sends the sweep to a Dask cluster, the other runs it in the local pool. The
    claims (mcs.experiments.claims) keep them apart: between them every job ran, and none twice."""
    methods = ("heuristic", "random", "mlp-happo")
    command = [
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
        str(tmp_path),
    ] + [arg for m in methods for arg in ("--method", m)]
    env = dict(os.environ, PYTHONHASHSEED="0")
    runners = [
        subprocess.Popen(
            command + extra,
            cwd=Path(__file__).resolve().parent.parent,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for extra in (["--scheduler", "local:1"], [])
    ]
    outputs = [runner.communicate(timeout=600)[0] for runner in runners]
    assert all(runner.returncode == 0 for runner in runners), outputs
    ran = [int(output.split(" job(s) run")[0].split()[-1]) for output in outputs]
    jobs = all_jobs(("5",), "smoke", methods=methods)
    assert sum(ran) == len(jobs), outputs
    assert all(is_done(tmp_path, job) for job in jobs)
    assert not list(tmp_path.glob("*.claim"))


def _scheduler(tmp_path: Path) -> tuple[subprocess.Popen, Path, str]:
    scheduler_file = tmp_path / "scheduler.json"
    process = _start(
        [
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(scheduler_file),
        ],
        tmp_path / "scheduler.log",
    )
    deadline = time.monotonic() + 60
    while not scheduler_file.is_file() and time.monotonic() < deadline:
        time.sleep(0.2)
    return process, scheduler_file, json.loads(scheduler_file.read_text())["address"]


@pytest.mark.slow
def test_with_a_shared_folder_the_next_worker_goes_on_from_the_lost_ones_checkpoint(tmp_path):
    """One HAPPO job (slots made long, so that an iteration takes a while) on a real scheduler with one
    worker, checkpointed after every iteration; that worker is killed once the checkpoint exists and a
    second one joins. The job ends on the second worker from the checkpoint, with the record of an
    uninterrupted run, and its checkpoint is gone."""
    out, base = tmp_path / "out", {"num_slots": 200}
    (job,) = all_jobs(("3",), "smoke", 1, ("mlp-happo",), base)
    processes = []
    try:
        scheduler, scheduler_file, address = _scheduler(tmp_path)
        processes.append(scheduler)
        worker = [
            "worker",
            "--scheduler-file",
            str(scheduler_file),
            "--nthreads",
            "1",
            "--nworkers",
            "1",
            "--no-dashboard",
        ]
        processes.append(_start(worker, tmp_path / "worker0.log"))
        sweep = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "mcs",
                "reproduce",
                "--budget",
                "smoke",
                "--figure",
                "3",
                "--seeds",
                "1",
                "--method",
                "mlp-happo",
                "--set",
                "num_slots=200",
                "--no-progress",
                "--out",
                str(out),
                "--scheduler",
                address,
                "--shared-folder",
                "--checkpoint-every",
                "0",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        deadline = time.monotonic() + 300
        while (
            not checkpoint_path(out, job.name).is_file()
            and sweep.poll() is None
            and time.monotonic() < deadline
        ):
            time.sleep(0.05)
        _stop(processes[1])  # the worker, with the job half done
        assert not is_done(out, job)
        processes.append(_start(worker, tmp_path / "worker1.log"))
        output, _ = sweep.communicate(timeout=600)
        assert sweep.returncode == 0, output[-3000:]
    finally:
        for process in processes:
            _stop(process)
    (record,) = load_results(out)
    assert record["resumed"] == {"episodes": 8}, output[-3000:]
    whole, curves, _ = run_job(job)
    assert record["evaluation"] == whole["evaluation"] and record["validation"] == whole["validation"]
    for key, curve in curves.items():
        np.testing.assert_array_equal(record["curves"][key], curve.astype(np.float32))  # stored as float32
    assert not checkpoint_path(out, job.name).exists() and not list(out.glob("*.claim"))
