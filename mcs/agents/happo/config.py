"""The trainer's hyperparameters: :class:`~mcs.agents.happo.config.HAPPOConfig`, its presets, and the settings
it holds per agent type (``HAPPOConfig.per_type``, read through
:class:`~mcs.agents.happo.config.TypeSettings`); :func:`~mcs.agents.happo.config.ignored_settings` names the
changes that would have no effect on given agent groups.

Settings per agent type
    ``per_type`` maps an agent type of the environment (:func:`mcs.envs.multiagent.agent_type`: ``"scout"``
    for the agents ``"scout_0"``, ``"scout_1"``, ...) to the settings its agents take instead of the
    general ones, ``{"scout": {"gamma": 0.0, "actor_lr": 1e-3}}``; a setting a type's entry leaves out
    is the general field of the same name. The settings are those of :class:`TypeSettings`
    (:data:`~mcs.agents.happo.config.SETTINGS`). The default is the book's environment's
    (:data:`~mcs.agents.happo.config.DEFAULT_PER_TYPE`: users discount 0, UAVs 0.9 and step more slowly); on
    an environment without those types its entries do nothing, while a changed entry for a type the
    environment lacks is refused when the trainer meets the environment (:func:`ignored_settings`).

    One setting is written ``per_type.<type>.<setting>`` where a configuration is changed by name
    (:meth:`HAPPOConfig.replace`, :meth:`HAPPOConfig.from_dict`, ``mcs.agents.train`` keyword overrides,
    ``python -m mcs train --set happo.per_type.uav.gamma=0.8``): it changes that entry and keeps the
    others. The older flat names of the book's environment, ``gamma_users``, ``gamma_uavs``,
    ``actor_lr_users`` and ``actor_lr_uavs`` (:data:`~mcs.agents.happo.config.OLDER_SPELLINGS`), are read the
    same way: the result records and the job names of the experiments written before ``per_type`` use them.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass

from mcs.agents.networks import ACTOR_KIND, ActorConfig
from mcs.core.validation import (
    DICT,
    NAMES,
    POSITIVE_INT,
    SIZES,
    check,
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
    rules,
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
    """What HAPPOConfig sets per agent type: the settings in effect for one type's agents."""

    actor_lr: float  # Adam step of the type's actors
    gamma: float  # discount of the type's agents (per-agent critics)


SETTINGS = tuple(f.name for f in dataclasses.fields(TypeSettings))  #: the settings a per_type entry may hold
#: The book's environment's settings per agent type, the default of HAPPOConfig.per_type.
DEFAULT_PER_TYPE = {
    "user": {"actor_lr": 1e-3, "gamma": 0.0},  # a user's action affects only its own slot
    "uav": {"actor_lr": 1e-4, "gamma": 0.9},
}
#: The fields' older names, as the committed records' ``trainer_config`` spell them -> their names now.
OLDER_NAMES = {"user_relative_features": "actor_relative_features"}
#: The older flat names of the book's environment's per-type settings -> (agent type, setting); read
#: wherever a configuration is changed by name, and in the result records written before per_type.
OLDER_SPELLINGS = {
    "actor_lr_users": ("user", "actor_lr"),
    "actor_lr_uavs": ("uav", "actor_lr"),
    "gamma_users": ("user", "gamma"),
    "gamma_uavs": ("uav", "gamma"),
}
PER_TYPE_PREFIX = "per_type."


def per_type_key(key: str) -> tuple[str, str] | None:
    """``(agent type, setting)`` that the name ``key`` spells, ``per_type.<type>.<setting>`` or one of
    :data:`~mcs.agents.happo.config.OLDER_SPELLINGS`; ``None`` for any other name. ``ValueError`` for a
    ``per_type.`` name of another shape."""
    if key in OLDER_SPELLINGS:
        return OLDER_SPELLINGS[key]
    if not key.startswith(PER_TYPE_PREFIX):
        return None
    parts = key[len(PER_TYPE_PREFIX) :].split(".")
    if len(parts) != 2 or not all(parts):
        raise ValueError(
            f"HAPPOConfig: {key!r}: one setting per agent type is written "
            f"per_type.<agent type>.<setting>, e.g. per_type.uav.gamma"
        )
    return parts[0], parts[1]


@dataclass(frozen=True)
class HAPPOConfig:
    """Every hyperparameter of the trainer. ``HAPPOConfig()`` is the best configuration measured here
    (``book/results/bench_train.txt``); :meth:`harl` is the HAPPO authors' defaults and :meth:`paper`
    the paper's architecture (separate actors, per-agent critics) with them. ``per_type`` holds the
    settings of the environment's agent types (see the module docstring); they reach the trainer
    through :meth:`type_settings`.
    """

    # --- actors (book: Modelling decisions, 'The networks')
    actor_kind: str = checked(ACTOR_KIND, "ckan")  # a kind of mcs.agents.networks.ACTOR_KINDS (make_actor)
    actor_overrides: dict = checked(DICT, default_factory=lambda: dict(TUNED_ACTOR))  # ActorConfig fields
    share_actor_types: tuple[str, ...] = checked(
        NAMES, ("user",)
    )  # types with one network for all their agents
    agent_one_hot: bool = flag(False)  # a shared network also sees the agent's one-hot index
    # users' actors see (dx, dy, distance) to each UAV: the policy computes them, unless the scenario's
    # observation already carries them (ScenarioConfig.user_relative_features); False with such a scenario
    # is refused (mcs.agents.policy.user_input_features). Called user_relative_features before (OLDER_NAMES)
    actor_relative_features: bool = flag(True)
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
    gamma: float = probability(
        0.99
    )  # discount of the types without their own in per_type and of the shared critic
    gae_lambda: float = probability(0.95)
    bootstrap_truncation: bool = flag(False)  # see mcs.agents.happo's docstring ("The episode end")
    # --- optimisation
    actor_lr: float = positive(1e-3)  # Adam step of the actors of types without their own in per_type
    # agent type -> {setting: value} of SETTINGS, in place of the general fields for that type's agents
    per_type: dict = checked(DICT, default_factory=lambda: copy.deepcopy(DEFAULT_PER_TYPE))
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
            object.__setattr__(
                self,
                "actor_overrides",
                {k: tuple(v) if isinstance(v, list) else v for k, v in self.actor_overrides.items()},
            )
        validate(self)
        object.__setattr__(self, "per_type", checked_per_type(self.per_type))
        self.actor_config()  # validates the overrides

    # --- presets
    @classmethod
    def harl(cls, **changes) -> HAPPOConfig:
        """The HAPPO authors' defaults (HARL): Adam 5e-4 (eps 1e-5), clip 0.2, 5 epochs, gamma 0.99,
        lambda 0.95, entropy 0.01, gradient norm 10, value normalisation, one shared critic on the
        team reward, separate actors, no observation normalisation or extra features."""
        preset = dict(
            actor_overrides=dict(ACTOR_SIZES),
            share_actor_types=(),
            actor_relative_features=False,
            critic="shared",
            critic_hidden=(128, 128),
            normalize_obs=False,
            gamma=0.99,
            gae_lambda=0.95,
            actor_lr=5e-4,
            per_type={},
            critic_lr=5e-4,
            adam_eps=1e-5,  # one discount and one step for every agent type
            ppo_epochs=5,
            critic_epochs=5,
            num_minibatches=1,
            clip_eps=0.2,
            entropy_coef=0.01,
            max_grad_norm=10.0,
            value_norm=True,
            num_envs=32,
        )
        return cls(**preset).replace(**changes)

    @classmethod
    def paper(cls, **changes) -> HAPPOConfig:
        """The paper's architecture (each agent its own actor and its own critic V_i(s)) with the
        authors' hyperparameters (the paper gives none)."""
        return cls.harl(**{"critic": "per_agent", **changes})

    # --- helpers
    def type_settings(self, agent_types: Iterable[str]) -> dict[str, TypeSettings]:
        """Agent type -> the settings in effect for its agents, for each of ``agent_types``: its entry
        of ``per_type``, and the general field of the same name for a setting the entry leaves out."""
        return {
            t: TypeSettings(**{s: self.per_type.get(t, {}).get(s, getattr(self, s)) for s in SETTINGS})
            for t in agent_types
        }

    def with_type_settings(self, agent_type: str, **settings) -> HAPPOConfig:
        """A copy whose ``per_type`` entry of ``agent_type`` has ``settings``
        (:data:`~mcs.agents.happo.config.SETTINGS`) changed, the rest of ``per_type`` kept:
        ``config.with_type_settings("uav", gamma=0.8)``."""
        return self.replace(
            **{f"{PER_TYPE_PREFIX}{agent_type}.{name}": value for name, value in settings.items()}
        )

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
        """A copy with ``changes``: fields by name (``per_type`` as a whole mapping), and single
        settings per agent type as ``per_type.<type>.<setting>`` or an older spelling
        (:data:`~mcs.agents.happo.config.OLDER_SPELLINGS`), which change that entry and keep the others. A
        setting given twice (two spellings, or a whole ``per_type`` that holds it too) is refused."""
        fields = {f.name for f in dataclasses.fields(self)}
        entries: dict[tuple[str, str], str] = {}  # (type, setting) -> the name that set it
        plain = {}
        for key, value in changes.items():
            spelled = None if key in fields else per_type_key(key)
            if spelled is None:
                plain[key] = value
                continue
            if spelled in entries:
                raise ValueError(
                    f"HAPPOConfig: {entries[spelled]} and {key} both set the {spelled[1]} of agent "
                    f"type {spelled[0]!r}; give one of them"
                )
            entries[spelled] = key
        unknown = sorted(set(plain) - fields)
        if unknown:
            raise ValueError(f"HAPPOConfig has no field(s) {unknown}")
        if entries:
            per_type = plain.get("per_type", self.per_type)
            if not isinstance(per_type, dict):
                raise ValueError(f"HAPPOConfig.per_type must be a dict, got {per_type!r}")
            per_type = {t: dict(entry) if isinstance(entry, dict) else entry for t, entry in per_type.items()}
            for (agent_type, setting), key in entries.items():
                given = plain.get("per_type", {}).get(agent_type)
                if isinstance(given, dict) and setting in given:
                    raise ValueError(
                        f"HAPPOConfig: per_type and {key} both set the {setting} of agent type "
                        f"{agent_type!r}; give one of them"
                    )
                entry = per_type.setdefault(agent_type, {})
                if not isinstance(entry, dict):
                    break  # checked_per_type names the entry
                entry[setting] = changes[key]
            plain["per_type"] = per_type
        return dataclasses.replace(self, **plain)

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
        """Inverse of :meth:`to_dict`; also reads the names :meth:`replace` reads, so a configuration
        written with the older spellings (:data:`~mcs.agents.happo.config.OLDER_SPELLINGS`, in the records of
        the experiments made before ``per_type``) comes back as the same settings, and the older names of
        fields (:data:`~mcs.agents.happo.config.OLDER_NAMES`)."""
        if not isinstance(data, dict):
            check_known_fields(cls, data)  # names the type it got
        data = {OLDER_NAMES.get(k, k): v for k, v in data.items()}
        fields = {k: v for k, v in data.items() if per_type_key(k) is None}
        check_known_fields(cls, fields)
        return cls(**fields).replace(**{k: v for k, v in data.items() if k not in fields})


def checked_per_type(per_type: dict) -> dict:
    """A copy of ``per_type`` (types and settings in sorted order), or ``ValueError`` naming the agent
    type, the setting and the value it refuses."""
    out = {}
    for agent_type in sorted(per_type, key=str):
        entry = per_type[agent_type]
        if not isinstance(agent_type, str) or not agent_type or any(c in agent_type for c in ".[]"):
            raise ValueError(
                f"HAPPOConfig.per_type: an agent type must be a non-empty str without '.', '[' "
                f"or ']', got {agent_type!r}"
            )
        where = f"HAPPOConfig.per_type.{agent_type}"
        if not isinstance(entry, dict):
            raise ValueError(f"{where} must be a dict of settings ({', '.join(SETTINGS)}), got {entry!r}")
        unknown = sorted(set(entry) - set(SETTINGS), key=str)
        if unknown:
            raise ValueError(
                f"{where} has no setting(s) {unknown}: the settings per agent type are {list(SETTINGS)}"
            )
        for setting in sorted(entry):
            check(f"{where}.{setting}", entry[setting], rules(HAPPOConfig)[setting])
        out[agent_type] = {setting: entry[setting] for setting in sorted(entry)}
    return out


def ignored_settings(config: HAPPOConfig, group_names: list[str]) -> list[str]:
    """Why each field that ``config`` changes from its default would have no effect on the agent
    groups ``group_names`` (empty: every change matters). A changed value that equals the value in
    effect (as in the :meth:`HAPPOConfig.harl` preset) is no mistake and is not reported. A ``per_type``
    entry for an agent type that none of the groups has is reported unless it is the default's entry, and
    so is a name of ``share_actor_types`` that is neither a type nor a group (unless the default's)."""
    default = HAPPOConfig()
    types = sorted({group_type(name) for name in group_names})
    out = []

    def changed(name):
        return getattr(config, name) != getattr(default, name)

    absent = [
        t for t, entry in config.per_type.items() if t not in types and entry != default.per_type.get(t)
    ]
    if absent:
        out.append(
            f"HAPPOConfig.per_type names agent type(s) {absent} that the environment lacks: its agent "
            f"types are {types}"
        )
    unshared = [
        name
        for name in config.share_actor_types
        if name not in types and name not in group_names and name not in default.share_actor_types
    ]
    if unshared:
        out.append(
            f"HAPPOConfig.share_actor_types names {unshared}, neither an agent type nor a group of the "
            f"environment: its agent types are {types}"
        )
    for setting in SETTINGS:
        if setting == "gamma" and config.critic == "shared":
            continue  # the shared critic discounts with gamma
        own = {t: config.per_type[t][setting] for t in types if setting in config.per_type.get(t, {})}
        if (
            len(own) == len(types)
            and changed(setting)
            and any(v != getattr(config, setting) for v in own.values())
        ):
            names = ", ".join(f"per_type.{t}.{setting} = {v}" for t, v in own.items())
            out.append(
                f"HAPPOConfig.{setting} = {getattr(config, setting)} has no effect on agents of types "
                f"{types}: {names} take effect"
            )
    if config.critic == "shared":
        for t in types:
            gamma = config.per_type.get(t, {}).get("gamma")
            if (
                gamma is not None
                and gamma != default.per_type.get(t, {}).get("gamma")
                and gamma != config.gamma
            ):
                out.append(
                    f"HAPPOConfig.per_type.{t}.gamma = {gamma} has no effect with critic='shared': "
                    f"the shared critic discounts with gamma = {config.gamma}"
                )
    if changed("agent_one_hot") and not any(config.shares_network(n) for n in group_names):
        out.append(
            "HAPPOConfig.agent_one_hot has no effect: no agent type shares a network "
            f"(share_actor_types = {config.share_actor_types})"
        )
    for name, switch in (("value_norm_beta", "value_norm"), ("obs_clip", "normalize_obs")):
        if changed(name) and not getattr(config, switch):
            out.append(f"HAPPOConfig.{name} has no effect with {switch}=False")
    return out
