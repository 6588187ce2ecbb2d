"""The committed result records of ``python -m mcs reproduce``: their seeds, their common test
episodes, their stored policies (a sample re-evaluates to its record) and the upper bound."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mcs.agents.happo import HAPPOConfig, TypeSettings
from mcs.agents.train import make_config
from mcs.core.seeds import TEST_SEEDS, TRAINING_SEEDS, VALIDATION_SEEDS
from mcs.experiments import (
    ANALYSIS_METHODS,
    DEFAULT_RESULTS_DIR,
    RUNS_DIR,
    job_from_record,
    load_results,
    policy_committed,
    reevaluation_check,
)
from mcs.experiments.happo_methods import VARIANTS as HAPPO_METHODS
from mcs.experiments.jobs import make_job


@pytest.fixture(scope="module")
def records():
    found = load_results(RUNS_DIR, budget="paper")
    assert found, f"no committed records under {RUNS_DIR}"
    return found


def _point(record) -> str:
    return json.dumps(record["config"], sort_keys=True)


def test_every_record_names_its_seeds_and_no_tuning_seed_is_a_test_episode(records):
    tuning, test = set(), set()
    for record in records:
        seeds = record["seeds"]
        assert all(s in TRAINING_SEEDS for s in seeds["training"]), record["job"]
        assert all(s in VALIDATION_SEEDS for s in seeds["validation"] + seeds.get("search", [])), record[
            "job"
        ]
        assert seeds["test"] and all(s in TEST_SEEDS for s in seeds["test"]), record["job"]
        tuning |= set(seeds["validation"]) | set(seeds.get("search", []))
        test |= set(seeds["test"])
    assert tuning and not tuning & test


def test_every_method_at_a_point_shares_its_test_episodes(records):
    by_point: dict[str, set] = {}
    for record in records:
        by_point.setdefault(_point(record), set()).add(tuple(record["seeds"]["test"]))
    assert all(len(sets) == 1 for sets in by_point.values())


def test_every_trained_job_stores_its_policy(records):
    for record in records:
        if record["method"] in ANALYSIS_METHODS:
            continue
        entry = record["policy"]
        if entry["kind"] in ("happo", "sb3"):  # all but the large network's learned policies
            assert (RUNS_DIR / entry["file"]).is_file() == policy_committed(job_from_record(record)), record[
                "job"
            ]
        if record["method"].endswith("-happo"):
            assert (RUNS_DIR / record["curves_file"]).is_file(), record["job"]


def test_every_trainer_config_reads_back_as_the_config_its_job_trains_with(records):
    """The records written before HAPPOConfig.per_type hold the older flat names (gamma_users, ...);
    each reads back as the configuration its job would train with now, and its job keeps its name."""
    learned = [r for r in records if r["method"] in HAPPO_METHODS]
    assert learned and any(r["trainer"] for r in learned)
    for record in learned:
        job = job_from_record(record)  # the name of the record's job, remade from its overrides
        config = HAPPOConfig.from_dict(record["trainer_config"])
        assert config == make_config(job.method, job.spec.num_envs, **dict(job.trainer)), record["job"]
        old = record["trainer_config"]
        if "gamma_users" in old:
            assert config.type_settings(["user", "uav"]) == {
                "user": TypeSettings(actor_lr=old["actor_lr_users"], gamma=old["gamma_users"]),
                "uav": TypeSettings(actor_lr=old["actor_lr_uavs"], gamma=old["gamma_uavs"]),
            }, record["job"]
    # a job asked for with the new spelling is the committed one
    renamed = make_job(
        "ckan-happo", 0, "paper", trainer={"per_type.user.actor_lr": 3e-4, "per_type.uav.actor_lr": 3e-5}
    )
    assert any(r["job"] == renamed.name for r in learned), renamed.name


def test_a_sample_of_stored_policies_reevaluates_to_its_record(records):
    """The first record (by job name) of every kind of policy, on its own test episodes: bitwise on the
    kernels that made it, within the tolerance of :mod:`mcs.core.kernels` on others (or where the record does
    not name its kernels)."""
    sample: dict[str, dict] = {}
    for record in records:
        kind = record.get("policy", {}).get("kind")
        if kind is not None:
            sample.setdefault(kind, record)
    assert set(sample) == {"happo", "sb3", "heuristic", "random", "mixed"}
    for record in sample.values():
        comparison = reevaluation_check(record, RUNS_DIR)
        assert comparison.agrees, (record["job"], comparison.statement)


def test_no_method_exceeds_the_upper_bound_on_any_test_episode(records):
    bounds = {_point(r): r["bound"]["bound_mbit_episodes"] for r in records if r["method"] == "upper-bound"}
    for record in records:
        if record["method"] in ANALYSIS_METHODS or _point(record) not in bounds:
            continue
        episodes = record["evaluation"]["processed_mbit_episodes"]
        assert all(p <= b for p, b in zip(episodes, bounds[_point(record)], strict=True)), record["job"]


def test_the_results_stay_compact():
    total = sum(p.stat().st_size for p in Path(DEFAULT_RESULTS_DIR).rglob("*") if p.is_file())
    assert total < 150e6, f"book/results holds {total / 1e6:.0f} MB"
