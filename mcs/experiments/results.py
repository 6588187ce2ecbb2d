"""The result records on disk, read back: where they live, what they cost, whether one of them
comes out the same when its job runs again, and the benchmark reports beside them."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch

from mcs.core.atomic import write_json_atomic
from mcs.core.kernels import Comparison, compare_evaluation, compare_retraining
from mcs.core.validation import check_int
from mcs.envs.evaluate import evaluate
from mcs.experiments import records
from mcs.experiments.jobs import figure_jobs, job_from_record, policy_committed
from mcs.experiments.provenance import REPO_ROOT, machine_info
from mcs.experiments.records import load_record_policy, read_record
from mcs.experiments.run import run_job
from mcs.model.config import ScenarioConfig

DEFAULT_RESULTS_DIR = REPO_ROOT / "book" / "results"
RUNS_DIR = DEFAULT_RESULTS_DIR / "runs"  # the records of `python -m mcs reproduce`, with their policies


def load_results(out_dir: Path | str = RUNS_DIR, budget: str | None = None) -> list[dict]:
    """Every result record under ``out_dir`` (optionally of one budget), sorted by job name, with
    its curves (:func:`mcs.experiments.records.load_results`)."""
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
    check_int("workers", workers, 1)
    per_method: dict[str, dict] = {}
    for record in records:
        row = per_method.setdefault(record["method"], {"jobs": 0, "seconds": 0.0})
        row["jobs"] += 1
        row["seconds"] += float(record["wall_s"])
    for row in per_method.values():
        row["mean_s"] = row["seconds"] / row["jobs"]
    total = sum(row["seconds"] for row in per_method.values())
    return {
        "per_method": dict(sorted(per_method.items())),
        "jobs": len(records),
        "seconds": total,
        "hours_on_workers": total / workers / 3600,
    }


#: The parts of the job list (in :data:`~mcs.experiments.jobs.FIGURES` order) and then the extra figures,
#: each key -> what it holds.
PARTS = {
    "3": "Fig. 3 and Fig. 4 (the curve runs)",
    "ablations": "the studies of chapters 9 and 11",
    "5": "Fig. 5 (the number of UAVs)",
    "6": "Fig. 6 (the UAV CPU frequency)",
    "optimality": "the bounds and the oracles",
    "large": "chapter 10's study of a larger network",
}


def cost_by_part(records: list[dict], budget: str = "paper") -> dict[str, dict]:
    """What each part of the job list and each extra figure (:data:`~mcs.experiments.results.PARTS`) has cost
    so far, from the records' ``wall_s``: per part the jobs ``planned``, the jobs ``done`` (with a record in
    ``records``) and their ``seconds``. A job that several parts need (the default scenario is a point of Fig.
    5 and of Fig. 6) counts in the first part that needs it, so the parts add up to every job they name."""
    wall = {r["job"]: float(r["wall_s"]) for r in records}
    claimed: set[str] = set()
    parts = {}
    for figure in PARTS:
        jobs = [job for job in figure_jobs(figure, budget) if job.name not in claimed]
        claimed |= {job.name for job in jobs}
        parts[figure] = {
            "planned": len(jobs),
            "done": sum(job.name in wall for job in jobs),
            "seconds": sum(wall.get(job.name, 0.0) for job in jobs),
        }
    return parts


RERUN_KEYS = ("processed_mbit_mean", "processed_mbit_ci95", "violation_rate")


def seed_means(path: Path | str) -> list[float]:
    """The test-episode processed Mbit of every seed of the job of record ``path`` in its folder (the
    records whose job names differ from its own in the seed only), in seed order."""
    path = Path(path)
    family = path.stem.rsplit("__seed", 1)[0]
    found = {}
    for other in path.parent.glob("*.json"):
        stem, _, seed = other.stem.rpartition("__seed")
        if stem == family and seed.isdigit():
            found[int(seed)] = read_record(other)["evaluation"]["processed_mbit_mean"]
    return [found[seed] for seed in sorted(found)]


@contextmanager
def _one_torch_thread() -> Iterator[None]:
    """One torch thread inside, as every job ran (the same reductions in the same order); the caller's
    after."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def reevaluate(record: dict, out_dir: Path | str) -> dict:
    """The evaluation of ``record``'s stored policy (in ``out_dir``) made again on its own test episodes,
    on one torch thread, as :func:`~mcs.experiments.run.run_job` made it."""
    with _one_torch_thread():
        return evaluate(
            load_record_policy(record, out_dir),
            ScenarioConfig.from_dict(record["config"]),
            episodes=record["budget_spec"]["eval_episodes"],
            seed=record["seeds"]["test"][0],
        )


def reevaluation_check(record: dict, out_dir: Path | str) -> Comparison:
    """:func:`reevaluate` held against the record's evaluation (:func:`mcs.core.kernels.compare_evaluation`:
    bitwise on the record's kernels, else within :data:`mcs.core.kernels.REEVALUATION_RTOL`), the machine
    read with the one thread it evaluated on."""
    with _one_torch_thread():
        again, here = reevaluate(record, out_dir), machine_info()
    return compare_evaluation(again, record["evaluation"], record["machine"], here)


def rerun_check(path: Path | str, out: Path | str | None = None) -> dict:
    """Rerun the job of one result file from its recorded configuration and seed, and compare.

    Returns (and writes atomically to ``out``, if given) a report with both runs' commit, machine,
    wall time and headline evaluation, ``difference_mbit`` (rerun minus original processed Mbit per
    episode), ``within_noise`` (the difference is inside the original's 95% interval over its
    evaluation episodes), whether the evaluation and the curves are bitwise identical, and
    ``comparison``, the one that decides (:func:`mcs.core.kernels.compare_retraining`: bitwise on the
    record's kernels, else within the spread over the job's seeds), as ``kind``, ``agrees`` and
    ``statement``; ``reevaluation``, the same for the record's stored policy evaluated again
    (:func:`reevaluation_check`; None where the repository leaves the policy out).
    """
    path = Path(path)
    try:
        record = read_record(path)
    except OSError as exc:
        raise ValueError(f"cannot read result file {path}: {exc}") from exc
    job = job_from_record(record)
    again, curves, _ = run_job(job, out_dir=path.parent)
    stored_curves = record.get("curves", {})

    def summary(r: dict) -> dict:
        return {
            "commit": r["commit"],
            "machine": r["machine"],
            "wall_s": r["wall_s"],
            **{key: r["evaluation"][key] for key in RERUN_KEYS},
        }

    difference = again["evaluation"]["processed_mbit_mean"] - record["evaluation"]["processed_mbit_mean"]
    identical_curves = curves.keys() == stored_curves.keys() and all(  # stored as float32
        np.array_equal(np.asarray(curves[k], dtype=np.float32), stored_curves[k]) for k in curves
    )
    comparison = compare_retraining(
        again["evaluation"], record, identical_curves, seed_means(path), again["machine"]
    )
    stored = "policy" in record and policy_committed(job)
    reevaluation = reevaluation_check(record, path.parent) if stored else None
    report = {
        "job": record["job"],
        "original": summary(record),
        "rerun": summary(again),
        "difference_mbit": difference,
        "within_noise": abs(difference) <= record["evaluation"]["processed_mbit_ci95"],
        "identical_evaluation": again["evaluation"] == record["evaluation"],
        "identical_curves": identical_curves,
        "comparison": dataclasses.asdict(comparison),
        "reevaluation": None if reevaluation is None else dataclasses.asdict(reevaluation),
    }
    if out is not None:
        write_json_atomic(Path(out), report)
    return report
