"""The methods made of other jobs' stored policies (:mod:`mcs.experiments.methods`), which train nothing:
the mixed policies (one method's users with another's UAVs, :data:`mcs.experiments.jobs.MIXED_METHODS`)
and the analyses of chapter 11, the upper bound of every test episode and the oracles on the UAV
trajectories of stored policies.
"""

from __future__ import annotations

from mcs.analysis.bounds import upper_bounds
from mcs.analysis.oracles import oracles
from mcs.core.seeds import TEST_SEED, VALIDATION_SEED
from mcs.envs.evaluate import MixedPolicy, batch_seeds
from mcs.experiments.jobs import MIXED_METHODS, ORACLE_SOURCES, make_job, mixed_sources
from mcs.experiments.methods import Method, PolicyKind, Trained, register_method, register_policy_kind
from mcs.experiments.run import JobContext

MIXED_LABELS = {
    "ckan-users+heuristic-uavs": "CKAN users + heuristic UAVs",
    "heuristic-users+ckan-uavs": "heuristic users + CKAN UAVs",
}


def mix(context: JobContext) -> Trained:
    """The users' policy of one source job with the UAVs' of the other; the record names both."""
    parts, entry = {}, {"kind": "mixed"}
    for role, source in mixed_sources(context.job).items():
        parts[role] = context.source_policy(source)
        entry[role] = source.name
    return Trained(MixedPolicy(parts["users"], parts["uavs"]), stored=entry)


def bound(context: JobContext) -> dict:
    """:func:`mcs.analysis.bounds.upper_bounds` on the test episodes."""
    return {"bound": upper_bounds(context.cfg, context.spec.eval_episodes, TEST_SEED)}


def oracle_sources(job) -> dict:
    return {method: make_job(method, job.seed, job.budget, **dict(job.scenario)) for method in ORACLE_SOURCES}


def oracles_of_sources(context: JobContext) -> dict:
    """:func:`mcs.analysis.oracles.oracles` per source method, fitted on the validation episodes and
    scored on the test episodes."""
    found = {}
    for source in oracle_sources(context.job).values():
        found[source.method] = oracles(
            context.source_policy(source), context.cfg, VALIDATION_SEED, TEST_SEED, context.spec.eval_episodes
        )
    return {"oracles": found}


def _validation_seeds(job, spec) -> dict:
    return {"validation": batch_seeds(VALIDATION_SEED, spec.eval_episodes, None)}


def _load_mixed(entry, cfg, out_dir, load_source):
    return MixedPolicy(load_source(entry["users"]), load_source(entry["uavs"]))


register_policy_kind(PolicyKind("mixed", None, None, load=_load_mixed))
for _name in MIXED_METHODS:
    register_method(Method(_name, MIXED_LABELS[_name], train=mix, sources=mixed_sources, seeded=True))
register_method(Method("upper-bound", "upper-bound", analyse=bound, record_key="bound"))
register_method(
    Method(
        "oracles",
        "oracles",
        analyse=oracles_of_sources,
        record_key="oracles",
        sources=oracle_sources,
        seeded=True,
        extra_seeds=_validation_seeds,
    )
)
