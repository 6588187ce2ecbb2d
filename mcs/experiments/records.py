"""Result records on disk: one JSON record per job, with its training curves and its trained policy
beside it (book: Modelling decisions, 'Figures and intervals').

The files of job ``<name>`` in a results folder:

- ``<name>.json``: the record (:func:`mcs.experiments.run_job <mcs.experiments.run.run_job>`), written last,
  so a record that exists names a complete job;
- ``<name>.curves.npz``: the per-episode training curves of a HAPPO method, compressed float32 arrays
  (the record's ``curves_file``);
- ``<name>.policy.pt`` (a HAPPO policy, :func:`mcs.load_policy <mcs.agents.policy.load_policy>`) or
  ``<name>.sb3.zip`` (an SB3 model, :meth:`mcs.baselines.sb3.SB3Policy.load`): the policy the record evaluated
  (its ``policy`` entry names the file; the repository leaves out the large network's learned policies,
  :func:`mcs.experiments.policy_committed <mcs.experiments.jobs.policy_committed>`). The heuristic and the
  random policy need no file: the entry holds the heuristic's partition and the random policy's seed; a mixed
  policy's entry names the two records it combines.

Every file is written atomically, so a run killed at any point leaves complete files only, and
:func:`load_record_policy` rebuilds the exact policy of any record, so an evaluation can be redone
without training again. A record is read only when it is complete (:func:`record_problem`: the keys
and their types, the per-episode arrays' lengths, the files it names); :func:`load_results` refuses a
folder with an incomplete one, naming the file and its first problem.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from mcs.core.atomic import write_atomic, write_json_atomic
from mcs.experiments.jobs import job_from_record, policy_committed
from mcs.experiments.methods import METHODS, POLICY_KINDS, store_policy
from mcs.model.config import ScenarioConfig

CURVES_SUFFIX = ".curves.npz"


def record_path(out_dir: Path | str, name: str) -> Path:
    return Path(out_dir) / f"{name}.json"


def write_curves(path: Path | str, curves: dict) -> None:
    """``curves`` (name -> 1-D sequence) as a compressed ``.npz`` of float32 arrays, atomically."""
    arrays = {key: np.asarray(values, dtype=np.float32) for key, values in curves.items()}
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    write_atomic(path, lambda handle: handle.write(buffer.getvalue()), binary=True)


def read_curves(path: Path | str) -> dict[str, np.ndarray]:
    with np.load(Path(path)) as data:
        return {key: data[key] for key in data.files}


def write_record(out_dir: Path | str, record: dict, curves: dict | None = None, policy=None) -> Path:
    """Write the curves and the policy of ``record`` beside it, then the record (atomically, last)."""
    out_dir = Path(out_dir)
    name = record["job"]
    record = dict(record)
    if curves:
        record["curves_file"] = name + CURVES_SUFFIX
        write_curves(out_dir / record["curves_file"], curves)
    if policy is not None:
        record["policy"] = store_policy(policy, out_dir, name)
    path = record_path(out_dir, name)
    write_json_atomic(path, record)
    return path


# --------------------------------------------------------------------------- what a complete record holds
NUMBER = (int, float)
REQUIRED = {
    "job": str,
    "commit": str,
    "config": dict,
    "scenario": dict,
    "trainer": dict,
    "seed": int,
    "seeds": dict,
    "budget": str,
    "budget_spec": dict,
    "method": str,
    "wall_s": NUMBER,
    "machine": dict,
}
EVALUATION = {
    "processed_mbit_mean": NUMBER,
    "objective_mbit_mean": NUMBER,
    "violation_rate": NUMBER,
    "processed_mbit_episodes": list,
    "objective_mbit_episodes": list,
}


def _kind_problem(owner: str, data: dict, kinds: dict) -> str | None:
    for key, kind in kinds.items():
        if key not in data:
            return f"{owner}has no {key!r}"
        value = data[key]
        if not isinstance(value, kind) or (isinstance(value, bool) and kind in (int, NUMBER)):
            return f"{owner}{key!r} is {type(value).__name__} {value!r:.40}"
    return None


def record_problem(record, path: Path | str) -> str | None:
    """The first reason why ``record`` (as read from ``path``) is not a complete result record, or None."""
    path = Path(path)
    if not isinstance(record, dict):
        return f"it holds a {type(record).__name__}, not a record"
    problem = _kind_problem("it ", record, REQUIRED)
    if problem:
        return problem
    if record["job"] != path.stem:
        return f"its job {record['job']!r} is not its file name"
    episodes = record["budget_spec"].get("eval_episodes")
    method = METHODS.get(record["method"])
    if method is not None and method.is_analysis:  # what an analysis job holds instead of an evaluation
        key = method.record_key
        return None if isinstance(record.get(key), dict) else f"it has no {key!r}"
    for split in ("evaluation", "validation"):
        if not isinstance(record.get(split), dict):
            return f"it has no {split!r}"
        problem = _kind_problem(f"its {split} ", record[split], EVALUATION)
        if problem:
            return problem
        if len(record[split]["processed_mbit_episodes"]) != episodes:
            return (
                f"its {split} holds {len(record[split]['processed_mbit_episodes'])} episodes, not {episodes}"
            )
    entry = record.get("policy")
    if not isinstance(entry, dict) or "kind" not in entry:
        return "it names no stored policy"
    named = [entry["file"]] if _stored_in_a_file(entry["kind"]) else []
    named += [record["curves_file"]] if "curves_file" in record else []
    missing = [name for name in named if not (path.parent / str(name)).is_file()]
    if missing and missing[0] == entry.get("file") and not _policy_committed(record):
        missing.pop(0)  # a policy the repository leaves out
    return f"the file {missing[0]} it names is missing" if missing else None


def _stored_in_a_file(kind: str) -> bool:
    return kind in POLICY_KINDS and POLICY_KINDS[kind].suffix is not None


def _policy_committed(record: dict) -> bool:
    """Whether the record's policy file belongs beside it (:func:`mcs.experiments.policy_committed
    <mcs.experiments.jobs.policy_committed>`); a record whose fields make no job is held to every file it
    names."""
    try:
        return policy_committed(job_from_record(record))
    except ValueError:
        return True


def read_record(path: Path | str) -> dict:
    """One complete record with its curves as arrays (``{}`` for a method that does not train);
    ValueError naming the file and its first problem otherwise (:func:`record_problem`)."""
    path = Path(path)
    try:
        record = json.loads(path.read_text())
    except ValueError as exc:
        raise ValueError(f"result record {path} is not valid JSON: {exc}") from exc
    problem = record_problem(record, path)
    if problem is None and "curves_file" in record:
        try:
            record["curves"] = read_curves(path.parent / record["curves_file"])
        except (OSError, ValueError, KeyError) as exc:
            problem = f"its curves file {record['curves_file']} cannot be read ({exc})"
        else:
            lengths = {len(curve) for curve in record["curves"].values()}
            if lengths != {record["budget_spec"]["episodes"]}:
                problem = (
                    f"its curves hold {sorted(lengths)} episodes, not {record['budget_spec']['episodes']}"
                )
    if problem:
        raise ValueError(f"result record {path} is incomplete: {problem}")
    record.setdefault("curves", {})
    return record


def load_results(out_dir: Path | str, budget: str | None = None) -> list[dict]:
    """Every result record under ``out_dir`` (optionally of one budget), sorted by job name. A file that
    is not a complete record raises ValueError naming it (``python -m mcs reproduce`` moves such a file
    aside and runs its job again); none is skipped without a word."""
    records = []
    for path in sorted(Path(out_dir).glob("*.json")):
        record = read_record(path)
        if budget is None or record["budget"] == budget:
            records.append(record)
    return records


def load_record_policy(record: dict, out_dir: Path | str):
    """The policy a record evaluated, rebuilt from its ``policy`` entry (and file, in ``out_dir``) by its
    kind's :attr:`mcs.experiments.methods.PolicyKind.load`."""
    entry = record.get("policy")
    if not isinstance(entry, dict) or "kind" not in entry:
        raise ValueError(f"record {record.get('job')!r} has no stored policy")
    kind = entry["kind"]
    if kind not in POLICY_KINDS:
        raise ValueError(f"record {record.get('job')!r}: unknown policy kind {kind!r}")
    out_dir = Path(out_dir)
    if _stored_in_a_file(kind) and not (out_dir / entry["file"]).is_file() and not _policy_committed(record):
        raise FileNotFoundError(
            f"{entry['file']} is not in {out_dir}: the repository does not commit the policies of the large "
            f"network's learned jobs; `python -m mcs reproduce --budget {record['budget']} --figure large "
            f"--method {record['method']} --out DIR` trains them again and writes them into DIR"
        )

    def load_source(name: str):
        return load_record_policy(read_record(record_path(out_dir, name)), out_dir)

    return POLICY_KINDS[kind].load(entry, ScenarioConfig.from_dict(record["config"]), out_dir, load_source)
