"""The trainer's hyperparameters: :class:`HAPPOConfig`, its presets, and the settings it holds per
agent type (:class:`TypeSettings`); :func:`ignored_settings` names the changes that would have no
effect on given agent groups.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass

from mcs.agents.networks import ACTOR_KIND, ActorConfig
from mcs.core.validation import (
    DICT,
    NAMES,
    POSITIVE_INT,
    SIZES,
    check_known_fields,
    checked,
    choice,
    flag,
    lists_to_tuples,
    non_negative,
    number_rule,
    optional,
    positive,
    positive_int,
    probability,
    validate,
)
from mcs.envs.multiagent import group_type

CRITIC_MODES = ("per_agent", "shared")
# Actor sizes of every preset (the paper gives none): one convolution layer of 4 filters, which keeps
# the figures' training budget affordable on a CPU (the networks' default has two layers, (8, 16)).
ACTOR_SIZES = {"cnn_channels": (4,)}
# The tuned exploration: initial std 0.5 sigmoid(-1) = 0.134, below the authors' 0.37.
TUNED_ACTOR = {**ACTOR_SIZES, "std_init_logit": -1.0}


@dataclass(frozen=True)
class TypeSettings:
    """What HAPPOConfig sets per agent type."""

    actor_lr: float  # Adam step of the type's actors
    gamma: float  # discount of the type's agents (per-agent critics)


# The agent types with fields of their own (the crowdsensing environment's): setting -> HAPPOConfig
# field. Every other type takes the field named as the setting (actor_lr, gamma).
TYPE_FIELDS = {
    "user": {"actor_lr": "actor_lr_users", "gamma": "gamma_users"},
    "uav": {"actor_lr": "actor_lr_uavs", "gamma": "gamma_uavs"},
}
SETTINGS = tuple(f.name for f in dataclasses.fields(TypeSettings))


def setting_fields(agent_type: str) -> dict[str, str]:
    """Setting -> the HAPPOConfig field that holds it for agents of ``agent_type``."""
    return TYPE_FIELDS.get(agent_type, {name: name for name in SETTINGS})


@dataclass(frozen=True)
class HAPPOConfig:
    """Every hyperparameter of the trainer. ``HAPPOConfig()`` is the best configuration measured here
    (``book/results/bench_train.txt``); :meth:`harl` is the HAPPO authors' defaults and :meth:`paper`
    the paper's architecture (separate actors, per-agent critics) with them. The per-type fields
    (``gamma_users``, ``actor_lr_uavs``, ...) reach the trainer through :meth:`type_settings`.
    """

    # --- actors (book: Modelling decisions, 'The networks')
    actor_kind: str = checked(ACTOR_KIND, "ckan")  # a kind of mcs.agents.networks.ACTOR_KINDS (make_actor)
    actor_overrides: dict = checked(DICT, default_factory=lambda: dict(TUNED_ACTOR))  # ActorConfig fields
    share_actor_types: tuple[str, ...] = checked(NAMES, ("user",))  # types with one network for all their agents
    agent_one_hot: bool = flag(False)  # a shared network also sees the agent's one-hot index
    # users' actors see (dx, dy, distance) to each UAV: the policy computes them, unless the scenario's
    # observation already carries them (ScenarioConfig.user_relative_features); False with such a scenario
    # is refused (mcs.agents.policy.user_input_features)
    user_relative_features: bool = flag(True)
    # --- critics
    # "per_agent": V_i(s) on each agent's reward; "shared": V(s) on the team reward
    critic: str = choice("per_agent", CRITIC_MODES)
    critic_hidden: tuple[int, ...] = checked(SIZES, (32, 32))
    value_norm: bool = flag(True)  # running normalisation of the value targets (HARL's ValueNorm)
    value_norm_beta: float = checked(number_rule(0.0, 1.0, low_open=True), 0.99999)  # ValueNorm's EMA weight
    # --- rollouts
    num_envs: int = positive_int(32)  # E parallel environments
    # T steps per iteration; None: the environment's episode length
    rollout_length: int | None = checked(optional(POSITIVE_INT), None)
    normalize_obs: bool = flag(True)  # running mean/std normalisation of observations and of the state
    obs_clip: float = positive(10.0)  # normalised inputs clipped to +-obs_clip
    # --- returns
    gamma: float = probability(0.99)  # discount of the types without a field of their own and of the shared critic
    gamma_users: float = probability(0.0)  # a user's action affects only its own slot
    gamma_uavs: float = probability(0.9)
    gae_lambda: float = probability(0.95)
    bootstrap_truncation: bool = flag(False)  # see mcs.agents.happo's docstring ("The episode end")
    # --- optimisation
    actor_lr: float = positive(1e-3)  # Adam step of the actors of types without a field of their own
    actor_lr_users: float = positive(1e-3)
    actor_lr_uavs: float = positive(1e-4)
    critic_lr: float = positive(1e-3)
    adam_eps: float = positive(1e-5)
    ppo_epochs: int = positive_int(3)  # epochs of each block's surrogate per iteration (HARL: 5)
    critic_epochs: int = positive_int(5)
    num_minibatches: int = positive_int(1)  # minibatches per epoch (over the T * E samples)
    clip_eps: float = non_negative(0.2)
    entropy_coef: float = non_negative(0.0)
    max_grad_norm: float = positive(10.0)  # per network (per critic for per-agent critics)
    normalize_advantages: bool = flag(True)  # A_hat = (A - mean) / std per agent
    # HAPPO's M <- M * block ratio; False: M = 1 for every block (MAPPO-style)
    sequential_correction: bool = flag(True)

    def __post_init__(self):
        lists_to_tuples(self, ("share_actor_types", "critic_hidden"))
        if isinstance(self.actor_overrides, dict):  # JSON lists back to tuples (ActorConfig's sizes)
            object.__setattr__(self, "actor_overrides", {k: tuple(v) if isinstance(v, list) else v
                                                         for k, v in self.actor_overrides.items()})
        validate(self)
        self.actor_config()  # validates the overrides

    # --- presets
    @classmethod
    def harl(cls, **changes) -> HAPPOConfig:
        """The HAPPO authors' defaults (HARL): Adam 5e-4 (eps 1e-5), clip 0.2, 5 epochs, gamma 0.99,
        lambda 0.95, entropy 0.01, gradient norm 10, value normalisation, one shared critic on the
        team reward, separate actors, no observation normalisation or extra features."""
        preset = dict(
            actor_overrides=dict(ACTOR_SIZES), share_actor_types=(), user_relative_features=False, critic="shared",
            critic_hidden=(128, 128), normalize_obs=False, gamma=0.99, gamma_users=0.99, gamma_uavs=0.99, gae_lambda=0.95,
            actor_lr=5e-4, actor_lr_users=5e-4, actor_lr_uavs=5e-4, critic_lr=5e-4, adam_eps=1e-5,
            ppo_epochs=5, critic_epochs=5, num_minibatches=1, clip_eps=0.2, entropy_coef=0.01,
            max_grad_norm=10.0, value_norm=True, num_envs=32,
        )
        preset.update(changes)
        return cls(**preset)

    @classmethod
    def paper(cls, **changes) -> HAPPOConfig:
        """The paper's architecture (each agent its own actor and its own critic V_i(s)) with the
        authors' hyperparameters (the paper gives none)."""
        return cls.harl(**{"critic": "per_agent", **changes})

    # --- helpers
    def type_settings(self, agent_types: Iterable[str]) -> dict[str, TypeSettings]:
        """Agent type -> the settings in effect for its agents, for each of ``agent_types``."""
        return {t: TypeSettings(**{s: getattr(self, name) for s, name in setting_fields(t).items()})
                for t in agent_types}

    def shares_network(self, group_name: str) -> bool:
        """Whether the agents of the group ``group_name`` share one network (its name or its type is
        in ``share_actor_types``)."""
        return group_name in self.share_actor_types or group_type(group_name) in self.share_actor_types

    def actor_config(self) -> ActorConfig:
        try:
            return ActorConfig(**self.actor_overrides)
        except TypeError as exc:
            raise ValueError(f"HAPPOConfig.actor_overrides: {exc}") from exc

    def replace(self, **changes) -> HAPPOConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """JSON-ready: tuples become lists (also inside ``actor_overrides``)."""
        def plain(value):
            if isinstance(value, tuple):
                return list(value)
            if isinstance(value, dict):
                return {k: plain(v) for k, v in value.items()}
            return value

        return {f.name: plain(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, data: dict) -> HAPPOConfig:
        check_known_fields(cls, data)
        return cls(**data)


def ignored_settings(config: HAPPOConfig, group_names: list[str]) -> list[str]:
    """Why each field that ``config`` changes from its default would have no effect on the agent
    groups ``group_names`` (empty: every change matters). A changed value that equals the value in
    effect (as in the :meth:`HAPPOConfig.harl` preset) is no mistake and is not reported."""
    default = HAPPOConfig()
    types = sorted({group_type(name) for name in group_names})
    fields = {t: setting_fields(t) for t in types}  # type -> setting -> the field in effect
    out = []

    def changed(name):
        return getattr(config, name) != getattr(default, name)

    for setting in SETTINGS:
        if setting == "gamma" and config.critic == "shared":
            continue  # the shared critic discounts with gamma
        used = {fields[t][setting]: getattr(config, fields[t][setting]) for t in types}
        if setting not in used and changed(setting) and any(v != getattr(config, setting) for v in used.values()):
            names = ", ".join(f"{k} = {v}" for k, v in used.items())
            out.append(f"HAPPOConfig.{setting} = {getattr(config, setting)} has no effect on agents of types "
                       f"{types}: {names} take effect")
    if config.critic == "shared":
        for name in (fields[t]["gamma"] for t in types):
            if name != "gamma" and changed(name) and getattr(config, name) != config.gamma:
                out.append(f"HAPPOConfig.{name} = {getattr(config, name)} has no effect with critic='shared': "
                           f"the shared critic discounts with gamma = {config.gamma}")
    if changed("agent_one_hot") and not any(config.shares_network(n) for n in group_names):
        out.append("HAPPOConfig.agent_one_hot has no effect: no agent type shares a network "
                   f"(share_actor_types = {config.share_actor_types})")
    for name, switch in (("value_norm_beta", "value_norm"), ("obs_clip", "normalize_obs")):
        if changed(name) and not getattr(config, switch):
            out.append(f"HAPPOConfig.{name} has no effect with {switch}=False")
    return out
