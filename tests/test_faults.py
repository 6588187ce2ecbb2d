"""Faults injected for real: damaged checkpoints and records, two runners on one folder, a writer killed
at random moments, a read-only and a full folder. Each gives a message that names the file or folder
and the reason, and nothing finished is lost or corrupted."""

from __future__ import annotations

import io
import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from mcs.__main__ import main
from mcs.agents.train import CHECKPOINT_FORMAT, TrainingRun
from mcs.core.atomic import write_json_atomic
from mcs.experiments import all_jobs, claims, is_done, load_results, make_job, reproduce, run_job
from mcs.experiments.records import REQUIRED
from mcs.experiments.run import checkpoint_path

REPO = Path(__file__).resolve().parent.parent
TINY = ["--set", "scenario.num_users=3", "--set", "scenario.num_uavs=2", "--set", "scenario.num_slots=5"]
SMOKE = {
    "figures": ("5",),
    "budget": "smoke",
    "methods": ("heuristic", "random", "mlp-happo"),
    "progress": False,
}


def _train(out: Path, *extra: str) -> int:
    return main(
        [
            "train",
            "--algo",
            "mlp-happo",
            "--num-envs",
            "4",
            "--out",
            str(out),
            "--no-progress",
            "--no-summary",
            *TINY,
            *extra,
        ]
    )


# --------------------------------------------------------------------------- checkpoints


def _moved_aside(path: Path, problem: str) -> str:
    """The line both callers print when they set the checkpoint ``path`` aside for ``problem``."""
    return f"{path}: {problem}; moved aside to {path.name}.invalid, and training starts from the beginning"


def _curves(run: Path) -> dict:
    return json.loads((run / "curves.json").read_text())["curves"]


def test_a_damaged_checkpoint_is_moved_aside_with_a_line_and_training_starts_again(tmp_path, capsys):
    run = tmp_path / "run"
    assert _train(run, "--episodes", "8") == 0
    path, good, fresh = run / "checkpoint.pt", (run / "checkpoint.pt").read_bytes(), _curves(run)
    rng = np.random.default_rng(0)
    for cut in [0, 1, *rng.integers(2, len(good) - 1, 4).tolist()]:  # truncated at random offsets
        path.write_bytes(good[:cut])
        capsys.readouterr()
        assert _train(run, "--episodes", "8") == 0
        message = capsys.readouterr().err
        assert message.startswith(
            f"{path}: cannot be read as a checkpoint, it is damaged or not one ("
        ) and message.endswith(
            "); moved aside to checkpoint.pt.invalid, and training starts from the beginning\n"
        )
        assert "resuming" not in message
        assert (run / "checkpoint.pt.invalid").read_bytes() == good[:cut]
        assert _curves(run) == fresh  # trained again from the beginning, to the same curves
    before = path.read_bytes()
    assert _train(run, "--episodes", "8", "--restart") == 0  # --restart ignores any checkpoint
    assert "earlier run's files are in" in capsys.readouterr().err
    assert (run / "set-aside-1" / "checkpoint.pt").read_bytes() == before and _curves(run) == fresh


def test_a_checkpoint_of_another_run_is_refused_and_one_of_another_format_set_aside(tmp_path, capsys):
    run = tmp_path / "run"
    assert _train(run, "--episodes", "8") == 0
    path, good = run / "checkpoint.pt", (run / "checkpoint.pt").read_bytes()
    assert _train(run, "--episodes", "16", "--set", "happo.per_type.user.actor_lr=0.01") == 2
    message = capsys.readouterr().err
    assert str(path) in message and "config.per_type.user.actor_lr" in message and "--restart" in message, (
        message
    )
    assert path.read_bytes() == good  # someone's good run: left as it is
    torch.save({"format": "mcs-happo-checkpoint-v0"}, path)
    assert _train(run, "--episodes", "8") == 0
    assert (
        _moved_aside(path, f"not a training checkpoint (format {CHECKPOINT_FORMAT})")
        in capsys.readouterr().err
    )
    assert _train(run, "--episodes", "8") == 0
    path.write_bytes(good)
    assert _train(run, "--episodes", "16") == 0  # the good checkpoint resumes
    assert "from iteration 2" in capsys.readouterr().err


def test_a_new_checkpoint_loads_with_weights_only_and_holds_no_pickled_objects(tmp_path):
    run = tmp_path / "run"
    assert _train(run, "--episodes", "8") == 0
    state = torch.load(run / "checkpoint.pt", weights_only=True)  # would fail on any pickled object
    assert state["format"] == CHECKPOINT_FORMAT and state["commit"] is None and state["extra"] == {}
    assert isinstance(state["trainer"]["env"]["arrays"]["uav_velocity"], torch.Tensor)


EARLIER = (
    "written by an earlier version of mcs (format mcs-happo-checkpoint-v1), which this version cannot resume"
)
PICKLED = (
    "it holds pickled Python objects (as checkpoints of earlier versions of mcs could), which this "
    "version does not load"
)


def test_a_checkpoint_of_an_earlier_version_is_set_aside_with_the_reason_by_the_command_line(
    tmp_path, capsys
):
    run = tmp_path / "run"
    assert _train(run, "--episodes", "8") == 0
    path, fresh = run / "checkpoint.pt", _curves(run)
    state = torch.load(path, weights_only=True)
    for earlier, problem in (
        ({**state, "format": "mcs-happo-checkpoint-v1"}, EARLIER),
        ({**state, "env": np.random.default_rng(0)}, PICKLED),
    ):  # an object needs pickles
        torch.save(earlier, path)
        capsys.readouterr()
        assert _train(run, "--episodes", "8") == 0
        message = capsys.readouterr().err
        assert _moved_aside(path, problem) in message and "resuming" not in message, message
        assert _curves(run) == fresh and (run / "checkpoint.pt.invalid").is_file()


# --------------------------------------------------------------------------- a job's checkpoint


def _interrupt_before(monkeypatch, iteration: int) -> None:
    """Make every training run stop (as a Ctrl-C would) when it is about to start ``iteration``."""
    step = TrainingRun.step

    def stepping(run):
        if run.iteration == iteration:
            raise KeyboardInterrupt
        step(run)

    monkeypatch.setattr(TrainingRun, "step", stepping)


def _cut_off(job, checkpoint: Path, monkeypatch) -> Path:
    """Run ``job`` with a checkpoint after every iteration, interrupted before its second iteration."""
    with monkeypatch.context() as patch:
        _interrupt_before(patch, 1)
        with pytest.raises(KeyboardInterrupt):
            run_job(job, "c0", checkpoint=checkpoint, checkpoint_every_s=0)
    return checkpoint


@pytest.fixture(scope="module")
def whole_job():
    """An uninterrupted smoke job of MLP-HAPPO (2 iterations of 8 episodes): its record and curves."""
    job = make_job("mlp-happo", 0, "smoke")
    record, curves, _ = run_job(job, "c0")
    return job, record, curves


def test_an_interrupted_job_goes_on_from_its_checkpoint_to_the_same_record(whole_job, tmp_path, monkeypatch):
    job, whole, whole_curves = whole_job
    checkpoint = _cut_off(job, tmp_path / "job.checkpoint.pt", monkeypatch)
    saved = torch.load(checkpoint, weights_only=True)  # named tensors and plain values, no pickled objects
    assert saved["commit"] == "c0" and saved["trainer"]["iteration"] == 1
    spent = saved["extra"]["spent"]
    assert spent["wall_s"] > 0
    record, curves, _ = run_job(job, "c0", checkpoint=checkpoint, checkpoint_every_s=0)
    assert record["resumed"] == {"episodes": 8} and "resumed" not in whole
    for split in ("evaluation", "validation"):
        assert record[split] == whole[split]  # bitwise: the same numbers as the uninterrupted job
    assert curves.keys() == whole_curves.keys()
    for name, curve in curves.items():
        np.testing.assert_array_equal(curve, whole_curves[name])
    assert record["wall_s"] >= spent["wall_s"] and record["cpu_s"] >= spent["cpu_s"]


def test_a_checkpoint_of_other_code_or_damaged_is_not_used(whole_job, tmp_path, monkeypatch, capsys):
    job, whole, _ = whole_job
    checkpoint = _cut_off(job, tmp_path / "job.checkpoint.pt", monkeypatch)
    good = checkpoint.read_bytes()
    capsys.readouterr()
    record, _, _ = run_job(job, "c1", checkpoint=checkpoint)  # saved by commit c0: not this code's
    assert "resumed" not in record and record["evaluation"] == whole["evaluation"]
    assert _moved_aside(checkpoint, "saved by commit c0, not c1") in capsys.readouterr().err
    state = torch.load(io.BytesIO(good), weights_only=True)
    earlier = {"commit": "c0", "run": {**state, "format": "mcs-happo-checkpoint-v1"}, "spent": state["extra"]}
    for damaged, problem in (
        (good[: len(good) // 2], "cannot be read as a checkpoint, it is damaged or not one"),
        (b"", "cannot be read as a checkpoint, it is damaged or not one (EOFError)"),
        (pickle.dumps({"format": "something else"}), "cannot be read as a checkpoint"),
        (_saved({"format": "something else"}), "not a training checkpoint"),
        (_saved(earlier), EARLIER),  # the runner's file of the earlier version
        (_saved({**state, "env": np.random.default_rng(0)}), PICKLED),
    ):
        checkpoint.write_bytes(damaged)
        record, _, _ = run_job(job, "c0", checkpoint=checkpoint)
        assert "resumed" not in record and record["evaluation"] == whole["evaluation"]
        said = capsys.readouterr().err
        assert f"{checkpoint}: {problem}" in said and said.strip().endswith(
            "; moved aside to job.checkpoint.pt.invalid, and training starts from the beginning"
        ), said
        assert (tmp_path / "job.checkpoint.pt.invalid").read_bytes() == damaged and not checkpoint.exists()
    with pytest.raises(ValueError, match="checkpoint_every_s must be a finite number >= 0, got -1"):
        run_job(job, "c0", checkpoint=checkpoint, checkpoint_every_s=-1)


def _saved(state) -> bytes:
    buffer = io.BytesIO()
    torch.save(state, buffer)
    return buffer.getvalue()


def test_both_callers_set_a_damaged_checkpoint_aside_with_the_same_line(
    whole_job, tmp_path, monkeypatch, capsys
):
    job, _, _ = whole_job
    checkpoint = _cut_off(job, tmp_path / "job" / "checkpoint.pt", monkeypatch)
    damaged = checkpoint.read_bytes()[:100]
    checkpoint.write_bytes(damaged)
    capsys.readouterr()
    run_job(job, "c0", checkpoint=checkpoint)
    by_the_runner = capsys.readouterr().err.strip().splitlines()
    run = tmp_path / "run"
    assert _train(run, "--episodes", "8") == 0
    (run / "checkpoint.pt").write_bytes(damaged)
    capsys.readouterr()
    assert _train(run, "--episodes", "8") == 0
    by_the_command_line = [line for line in capsys.readouterr().err.splitlines() if "moved aside" in line]
    assert len(by_the_runner) == 1 and "moved aside" in by_the_runner[0], by_the_runner
    assert [line.replace(str(run), "FOLDER") for line in by_the_command_line] == [
        by_the_runner[0].replace(str(tmp_path / "job"), "FOLDER")
    ]


def test_the_runner_resumes_a_cut_off_job_and_removes_its_checkpoint_once_recorded(
    whole_job, tmp_path, monkeypatch, capsys
):
    _, whole, _ = whole_job
    options = {
        "figures": ("3",),
        "budget": "smoke",
        "seeds": 1,
        "methods": ("mlp-happo",),
        "progress": False,
        "checkpoint_every_s": 0,
    }
    with monkeypatch.context() as patch:
        _interrupt_before(patch, 1)
        with pytest.raises(KeyboardInterrupt):
            reproduce(out_dir=tmp_path, **options)
    (job,) = all_jobs(("3",), "smoke", 1, ("mlp-happo",))
    assert checkpoint_path(tmp_path, job.name).is_file() and not list(tmp_path.glob("*.claim"))
    assert reproduce(out_dir=tmp_path, **options) == [job.name]
    (record,) = load_results(tmp_path)
    assert record["resumed"] == {"episodes": 8} and record["evaluation"] == whole["evaluation"]
    assert not checkpoint_path(tmp_path, job.name).exists()
    with pytest.raises(ValueError, match="checkpoint_every_s"):
        reproduce(out_dir=tmp_path, **{**options, "checkpoint_every_s": True})
    command = [
        "reproduce",
        "--budget",
        "smoke",
        "--out",
        str(tmp_path),
        "--no-progress",
        "--checkpoint-every",
    ]
    assert main([*command, "-5"]) == 2
    assert "checkpoint_every_s must be a finite number >= 0, got -5.0" in capsys.readouterr().err


def test_runners_that_start_together_never_remove_each_others_write_probe(tmp_path):
    """Every reproduce call first writes and removes a probe file; many at once on one folder (threads
    here, processes in the two-runner tests) must not trip over one another's."""
    from concurrent.futures import ThreadPoolExecutor

    from mcs.experiments.reproduction import check_writable

    with ThreadPoolExecutor(8) as pool:
        list(pool.map(lambda _: check_writable(tmp_path), range(200)))
    assert not list(tmp_path.iterdir())


# --------------------------------------------------------------------------- result records


@pytest.fixture(scope="module")
def smoke_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke")
    reproduce(out_dir=out, **SMOKE)
    return out


def _copy(folder: Path, tmp_path: Path) -> Path:
    target = tmp_path / "copy"
    shutil.copytree(folder, target)
    return target


def _trained_record(folder: Path) -> Path:
    return next(p for p in sorted(folder.glob("*.json")) if "mlp-happo" in p.name)


@pytest.mark.parametrize("key", [*REQUIRED, "evaluation", "validation", "policy"])
def test_a_record_without_a_required_key_is_named_not_skipped(smoke_folder, tmp_path, key):
    folder = _copy(smoke_folder, tmp_path)
    path = _trained_record(folder)
    record = json.loads(path.read_text())
    del record[key]
    path.write_text(json.dumps(record))
    with pytest.raises(ValueError, match=rf"{path.name} is incomplete: .*{key}"):
        load_results(folder)


def test_a_record_naming_a_missing_file_or_cut_short_is_refused(smoke_folder, tmp_path):
    folder = _copy(smoke_folder, tmp_path)
    path = _trained_record(folder)
    record = json.loads(path.read_text())
    (folder / record["policy"]["file"]).unlink()
    with pytest.raises(
        ValueError, match=rf"{path.name} is incomplete: the file .*policy.pt it names is missing"
    ):
        load_results(folder)
    shutil.copy(smoke_folder / record["policy"]["file"], folder / record["policy"]["file"])
    short = {**record, "evaluation": {**record["evaluation"], "processed_mbit_episodes": [1.0]}}
    path.write_text(json.dumps(short))
    with pytest.raises(ValueError, match="its evaluation holds 1 episodes, not 4"):
        load_results(folder)
    text = json.dumps(record)
    for cut in np.random.default_rng(1).integers(1, len(text) - 1, 5):  # truncated at random offsets
        path.write_text(text[:cut])
        with pytest.raises(ValueError, match=rf"result record .*{path.name} is (not valid JSON|incomplete)"):
            load_results(folder)


def test_reproduce_sets_an_incomplete_record_aside_and_runs_its_job_again(smoke_folder, tmp_path, capsys):
    folder = _copy(smoke_folder, tmp_path)
    path = _trained_record(folder)
    original = json.loads(path.read_text())
    path.write_text(json.dumps({k: v for k, v in original.items() if k != "evaluation"}))
    heuristic = next(p for p in sorted(folder.glob("*.json")) if "heuristic" in p.name)
    heuristic.write_text(heuristic.read_text()[:100])  # cut short: not JSON any more
    ran = reproduce(out_dir=folder, **SMOKE)
    assert sorted(ran) == sorted([path.stem, heuristic.stem])
    said = capsys.readouterr().out
    assert f"{path.name} is incomplete: it has no 'evaluation'; moved aside to {path.name}.invalid" in said
    assert f"{heuristic.name} is not valid JSON" in said
    assert (folder / f"{path.name}.invalid").is_file() and (folder / f"{heuristic.name}.invalid").is_file()
    again = json.loads(path.read_text())
    assert again["evaluation"] == original["evaluation"]  # the same job, run again, the same numbers
    assert len(load_results(folder)) == len(all_jobs(("5",), "smoke", methods=SMOKE["methods"]))


# --------------------------------------------------------------------------- one runner per job


def test_a_claim_appears_whole_and_leaves_no_temporary(tmp_path, monkeypatch):
    """A claim is written to a temporary and linked to its name: a runner killed before the link leaves
    no claim (only a hidden temporary, never read), so the job is free at once, not after a grace time."""
    assert claims.claim(tmp_path, "job")
    assert claims.holder(claims.claim_path(tmp_path, "job"))["pid"] == os.getpid()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["job.claim"]
    claims.release(tmp_path, "job")

    def killed(*args):  # the runner dies between writing its temporary and linking it
        raise KeyboardInterrupt

    monkeypatch.setattr(claims.os, "link", killed)
    with pytest.raises(KeyboardInterrupt):
        claims.claim(tmp_path, "other")
    monkeypatch.undo()
    assert not claims.claim_path(tmp_path, "other").exists()
    assert claims.claim(tmp_path, "other")  # free at once


def test_a_claim_is_exclusive_until_its_process_is_gone_or_it_is_too_old(tmp_path):
    assert claims.claim(tmp_path, "job") and not claims.claim(tmp_path, "job")  # held by a live process
    path = claims.claim_path(tmp_path, "job")
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    path.write_text(json.dumps({"host": os.uname().nodename, "pid": dead.pid, "since": time.time()}))
    assert claims.claim(tmp_path, "job")  # its process is gone: taken over
    path.write_text(
        json.dumps({"host": "elsewhere", "pid": 1, "since": time.time() - claims.CLAIM_TIMEOUT_S - 1})
    )
    assert claims.claim(tmp_path, "job")  # too old: taken over
    path.write_text(json.dumps({"host": "elsewhere", "pid": 1, "since": time.time()}))
    assert not claims.claim(tmp_path, "job")  # another host's fresh claim is respected
    claims.release(tmp_path, "job")
    assert path.is_file()  # a claim that is not this process's stays
    path.unlink()
    assert claims.claim(tmp_path, "job")
    claims.release(tmp_path, "job")
    assert not path.exists()


RACER = """
import json, sys, time
from mcs.experiments import claims
folder, start, rounds, gap = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
won = []
for r in range(rounds):
    time.sleep(max(0.0, start + r * gap - time.time()))
    won.append(claims.claim(folder, f"job{r}"))
print(json.dumps(won))
"""


@pytest.mark.slow
def test_runners_racing_for_a_stale_claim_take_it_over_once(tmp_path):
    """Six processes find the same stale claim at (nearly) the same instant, round after round: in each
    round exactly one of them takes the job over."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    rounds, gap = 40, 0.05
    for r in range(rounds):
        claims.claim_path(tmp_path, f"job{r}").write_text(
            json.dumps({"host": os.uname().nodename, "pid": dead.pid, "since": time.time()})
        )
    start = time.time() + 3.0  # every racer has imported mcs.experiments.claims by then
    racers = [
        subprocess.Popen(
            [sys.executable, "-c", RACER, str(tmp_path), str(start), str(rounds), str(gap)],
            cwd=REPO,
            stdout=subprocess.PIPE,
            text=True,
        )
        for _ in range(6)
    ]
    won = np.array([json.loads(racer.communicate(timeout=120)[0]) for racer in racers])
    assert won.sum(axis=0).tolist() == [1] * rounds
    assert sorted(path.name for path in tmp_path.iterdir()) == sorted(f"job{r}.claim" for r in range(rounds))


def test_a_fresh_claim_made_while_another_runner_takes_over_is_kept(tmp_path, monkeypatch):
    """The interleaving that a race produces, made certain: runner B finds a stale claim; before B acts,
    runner A takes it over and writes its own. B must not remove A's fresh claim, and must not run."""
    path, live = (
        claims.claim_path(tmp_path, "job"),
        subprocess.Popen([sys.executable, "-c", "input()"], stdin=subprocess.PIPE),
    )
    path.write_text(
        json.dumps({"host": "elsewhere", "pid": 1, "since": time.time() - claims.CLAIM_TIMEOUT_S - 1})
    )
    fresh = json.dumps({"host": os.uname().nodename, "pid": live.pid, "since": time.time()})
    real_is_stale, calls = claims.is_stale, []

    def a_takes_over_first(claim_file, now=None):
        judged = real_is_stale(claim_file, now)
        if not calls:  # B has judged the old claim stale; now A replaces it with its own
            path.unlink()
            path.write_text(fresh)
        calls.append(judged)
        return judged

    monkeypatch.setattr(claims, "is_stale", a_takes_over_first)
    try:
        assert not claims.claim(tmp_path, "job")  # B runs nothing
        assert path.read_text() == fresh  # and A's claim is in place
        assert [p.name for p in tmp_path.iterdir()] == ["job.claim"]  # nothing left aside
    finally:
        live.communicate("")


@pytest.mark.slow
def test_two_runners_on_one_folder_run_every_job_once(tmp_path):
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
    ] + [arg for m in SMOKE["methods"] for arg in ("--method", m)]
    env = dict(os.environ, PYTHONHASHSEED="0")
    runners = [
        subprocess.Popen(
            command, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        for _ in range(2)
    ]
    outputs = [runner.communicate(timeout=600)[0] for runner in runners]
    assert all(runner.returncode == 0 for runner in runners), outputs
    ran = [int(output.split(" job(s) run")[0].split()[-1]) for output in outputs]
    jobs = all_jobs(("5",), "smoke", methods=SMOKE["methods"])
    assert sum(ran) == len(jobs), outputs  # between them every job ran, and none twice
    assert all(is_done(tmp_path, job) for job in jobs)
    assert not list(tmp_path.glob("*.claim"))


# ----------------------------------------------------------------- writers killed, full and read-only folders

WRITER = """
import sys
from mcs.core.atomic import write_json_atomic
path, n = sys.argv[1], 0
while True:
    write_json_atomic(path, {"version": n % 2, "payload": [n % 2] * 200_000})
    n += 1
"""


def test_a_writer_killed_at_random_moments_leaves_the_old_file_or_the_new_one(tmp_path):
    target = tmp_path / "record.json"
    write_json_atomic(target, {"version": 0, "payload": [0] * 200_000})
    rng = np.random.default_rng(2)
    for _ in range(5):
        writer = subprocess.Popen([sys.executable, "-c", WRITER, str(target)], cwd=REPO)
        time.sleep(1.0 + float(rng.uniform(0.0, 1.5)))  # the writer starts, then writes over and over
        writer.send_signal(signal.SIGKILL)
        writer.wait()
        data = json.loads(target.read_text())  # always a whole file
        assert data["version"] in (0, 1) and data["payload"] == [data["version"]] * 200_000
    assert all(
        p.name.startswith(".record.json.") and p.suffix == ".tmp" for p in tmp_path.iterdir() if p != target
    )


@pytest.fixture
def small_filesystem(tmp_path):
    """A tmpfs of 64 KiB mounted at a folder of tmp_path (skipped where mounting is not allowed)."""
    mount = tmp_path / "small"
    mount.mkdir()
    if (
        os.geteuid() != 0
        or subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)], capture_output=True
        ).returncode
        != 0
    ):
        pytest.skip("this machine does not allow mounting a small tmpfs")
    try:
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], check=False)


def test_a_full_folder_fails_with_its_name_and_keeps_what_it_holds(small_filesystem):
    keep = small_filesystem / "finished.json"
    write_json_atomic(keep, {"finished": True})
    with pytest.raises(
        OSError,
        match=rf"cannot write big.json into the folder {small_filesystem} "
        r"\(No space left on device\); nothing was written",
    ):
        write_json_atomic(small_filesystem / "big.json", {"payload": list(range(100_000))})
    assert json.loads(keep.read_text()) == {"finished": True}
    assert sorted(p.name for p in small_filesystem.iterdir()) == ["finished.json"]  # no temporary file


def test_a_read_only_folder_fails_at_once_with_its_name(small_filesystem, capsys):
    keep = small_filesystem / "finished.json"
    write_json_atomic(keep, {"finished": True})
    subprocess.run(["mount", "-o", "remount,ro", str(small_filesystem)], check=True)
    start = time.monotonic()
    with pytest.raises(OSError, match=rf"into the folder {small_filesystem} \(Read-only file system\)"):
        reproduce(out_dir=small_filesystem, **SMOKE)
    assert time.monotonic() - start < 10  # before any job trains
    capsys.readouterr()
    assert (
        _train(small_filesystem / "run", "--episodes", "8") == 1
    )  # the command line: a message, no traceback
    said = capsys.readouterr().err
    assert said.startswith("error: ") and "Read-only file system" in said and str(small_filesystem) in said
    assert sorted(p.name for p in small_filesystem.iterdir()) == ["finished.json"]
    assert json.loads(keep.read_text()) == {"finished": True}
