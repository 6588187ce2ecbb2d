"""The baselines as methods of the experiments (:mod:`mcs.experiments.methods`): the heuristic (its time
partition searched on the validation episodes), the random policy and stable-baselines3's PPO on the
centralised view, with the way each policy is stored: the heuristic's partition and the random
policy's seed in the record itself, SB3's model in a zip file beside it.
"""

from __future__ import annotations

from mcs.baselines.heuristic import HeuristicPolicy, heuristic_policy
from mcs.baselines.sb3 import SB3Policy, train_sb3_ppo
from mcs.core.seeds import VALIDATION_SEED
from mcs.envs.evaluate import RandomPolicy, batch_seeds
from mcs.experiments.methods import Method, PolicyKind, Trained, register_method, register_policy_kind
from mcs.experiments.run import JobContext

SB3_SUFFIX = ".sb3.zip"


def train_heuristic(context: JobContext) -> Trained:
    """The heuristic, its partition searched on the budget's validation episodes."""
    policy = heuristic_policy(
        context.cfg, search_episodes=context.spec.heuristic_episodes, search_seed=VALIDATION_SEED
    )
    return Trained(policy)


def train_sb3(context: JobContext) -> Trained:
    """SB3 PPO, given as many env-steps as a learned method's episodes hold."""
    policy = train_sb3_ppo(
        context.cfg,
        total_env_steps=context.spec.episodes * context.cfg.num_slots,
        seed=context.job.seed,
        **dict(context.job.trainer),
    )
    return Trained(policy)


def make_random(context: JobContext) -> Trained:
    policy = RandomPolicy(context.cfg, seed=context.job.seed)
    return Trained(policy)


def _search_seeds(job, spec) -> dict:
    return {"search": batch_seeds(VALIDATION_SEED, spec.heuristic_episodes, None)}


def _store_heuristic(policy: HeuristicPolicy, out_dir, name: str) -> dict:
    search = policy.search
    return {
        "xi": list(policy.xi),
        "search": None
        if search is None
        else {"episodes": search.episodes, "seed": search.seed, "processed_mbit": search.processed_mbit},
    }


def _store_sb3(policy: SB3Policy, out_dir, name: str) -> dict:
    file = name + SB3_SUFFIX
    policy.save(out_dir / file)
    return {"file": file, "parameters": {"joint": sum(p.numel() for p in policy.model.policy.parameters())}}


register_policy_kind(
    PolicyKind(
        "sb3",
        SB3Policy,
        _store_sb3,
        suffix=SB3_SUFFIX,
        load=lambda entry, cfg, out_dir, load_source: SB3Policy.load(out_dir / entry["file"]),
    )
)
register_policy_kind(
    PolicyKind(
        "heuristic",
        HeuristicPolicy,
        _store_heuristic,
        load=lambda entry, cfg, out_dir, load_source: HeuristicPolicy(cfg, xi=entry["xi"]),
    )
)
register_policy_kind(
    PolicyKind(
        "random",
        RandomPolicy,
        lambda policy, out_dir, name: {"seed": policy.seed},
        load=lambda entry, cfg, out_dir, load_source: RandomPolicy(cfg, seed=entry["seed"]),
    )
)
register_method(
    Method(
        "heuristic",
        "heuristic",
        dict(color="k", marker="D", ls="--"),
        train=train_heuristic,
        extra_seeds=_search_seeds,
        order=4,
    )
)
register_method(
    Method(
        "sb3-ppo",
        "SB3 PPO (centralised)",
        dict(color="C4", marker="v", ls="-."),
        short_label="SB3 PPO",
        train=train_sb3,
        seeded=True,
        overrides=True,
        order=5,
    )
)
register_method(
    Method(
        "random",
        "random",
        dict(color="0.5", marker="x", ls=":"),
        train=make_random,
        fresh_per_split=True,
        order=6,
    )
)
