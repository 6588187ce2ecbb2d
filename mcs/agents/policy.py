"""The trained multi-agent policy: actors per agent group, observation normalisation, save and load.

A :class:`HAPPOPolicy` maps every group's observations ``(E, n, obs_dim)`` to actions
``(E, n, act_dim)`` in the raw action units (the environment clips to [-1, 1]). Per group:

1. optional input features computed from the observation (:class:`UserRelativeFeatures`: per UAV,
   the user's offset and horizontal distance to it; :func:`user_input_features` decides when;
   book: Modelling decisions, 'Observations and state'),
2. running observation normalisation, frozen in a saved policy (:class:`RunningMeanStd`),
3. the actors (:class:`GroupActors`): either one network shared by the group's agents, with the
   agent's one-hot index appended to its input, or one network per agent, evaluated together in
   one vectorised call (:class:`mcs.agents.networks.BatchedActors
   <mcs.agents.networks.batched.BatchedActors>`, stacked weights).

For the crowdsensing environment :meth:`HAPPOPolicy.act` has the signature every policy of this
project has (:mod:`mcs.envs.evaluate`): ``act(user_obs, uav_obs, deterministic=True)``.

``policy.save(path)`` writes the architectures, the weights, the normalisation statistics and the
training configuration; :func:`load_policy` rebuilds the same policy (identical actions).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from mcs.agents.networks import ActorConfig, BatchedActors, gaussian_log_prob, make_actor
from mcs.core.atomic import save_torch_atomic
from mcs.envs.multiagent import AgentGroup
from mcs.model.config import ScenarioConfig
from mcs.model.layout import RELATIVE_PER_UAV, user_relative_features

POLICY_FORMAT = "mcs-happo-policy-v1"


class RunningMeanStd:
    """Running mean and variance of vectors (parallel-variance update of Chan et al.), float64.

    ``normalize(x) = clip((x - mean) / sqrt(var + eps), -clip, clip)`` as float32. Starts at mean 0,
    variance 1 and a pseudo-count of ``1e-4`` (as the Gymnasium ``NormalizeObservation`` wrapper).
    """

    def __init__(self, dim: int, clip: float = 10.0, eps: float = 1e-8):
        self.mean = np.zeros(dim)
        self.var = np.ones(dim)
        self.count = 1e-4
        self.clip = float(clip)
        self.eps = float(eps)

    def update(self, x: np.ndarray) -> None:
        """Fold the rows of ``x`` (..., dim) into the statistics."""
        x = np.asarray(x, dtype=np.float64).reshape(-1, self.mean.shape[0])
        batch_count = x.shape[0]
        batch_mean = x.mean(axis=0)
        batch_var = x.var(axis=0)
        delta = batch_mean - self.mean
        total = self.count + batch_count
        self.mean = self.mean + delta * (batch_count / total)
        m2 = (
            self.var * self.count
            + batch_var * batch_count
            + delta * delta * (self.count * batch_count / total)
        )
        self.var = m2 / total
        self.count = total

    def normalize(self, x: np.ndarray) -> np.ndarray:
        scale = 1.0 / np.sqrt(self.var + self.eps)
        return np.clip((x - self.mean) * scale, -self.clip, self.clip).astype(np.float32)

    def state_dict(self) -> dict:
        return {
            "mean": torch.from_numpy(self.mean.copy()),
            "var": torch.from_numpy(self.var.copy()),
            "count": float(self.count),
            "clip": self.clip,
            "eps": self.eps,
        }

    def load_state_dict(self, state: dict) -> None:
        self.mean = state["mean"].numpy().astype(np.float64).copy()
        self.var = state["var"].numpy().astype(np.float64).copy()
        self.count = float(state["count"])
        self.clip = float(state["clip"])
        self.eps = float(state["eps"])


@dataclass(frozen=True)
class UserRelativeFeatures:
    """Append, per UAV u, ``[(x_u - x_k)/X, (y_u - y_k)/Y, d_h/X]`` to a user's observation.

    Computed from the observation itself by :func:`mcs.model.layout.user_relative_features`, the function
    the environment uses with ``ScenarioConfig.user_relative_features``, so a policy with these
    features runs on the paper's observation and sees the very numbers the environment would have
    appended. ``aspect`` is Y / X. :func:`user_input_features` decides when a policy has them.
    """

    num_uavs: int
    aspect: float = 1.0

    @property
    def extra_dim(self) -> int:
        return RELATIVE_PER_UAV * self.num_uavs

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        rel = user_relative_features(obs, self.num_uavs, self.aspect)
        return np.concatenate([obs, rel.astype(np.float32)], axis=-1)

    def to_dict(self) -> dict:
        return {"num_uavs": self.num_uavs, "aspect": self.aspect}


def user_input_features(
    scenario: ScenarioConfig, actors_see_relative: bool
) -> dict[str, UserRelativeFeatures]:
    """The input features of the users' actors for ``scenario``: the one rule joining the two flags.

    ``actors_see_relative`` (``HAPPOConfig.actor_relative_features``) says whether the users' actors see
    the relative features; ``scenario.user_relative_features`` whether the environment's observation
    already carries them. The features are computed once: by the environment when it carries them
    (no input feature, ``{}``), otherwise by the policy (``{"user": UserRelativeFeatures}``).
    Actors without the features on an observation that carries them cannot be had (the policy does
    not strip entries), so that combination raises ``ValueError``.
    """
    if scenario.user_relative_features and not actors_see_relative:
        raise ValueError(
            "HAPPOConfig.actor_relative_features=False asks for users' actors without the relative "
            "features, but ScenarioConfig.user_relative_features=True puts them in the observation; "
            "set one of the two to match the other"
        )
    if not actors_see_relative or scenario.user_relative_features:
        return {}
    return {"user": UserRelativeFeatures(scenario.num_uavs, scenario.area_y_m / scenario.area_x_m)}


class GroupActors(nn.Module):
    """The actor network(s) of one agent group.

    ``shared=True``: one network for all ``n`` agents; with ``one_hot`` its input is the observation
    followed by the agent's one-hot index (``n`` more entries; none when ``n == 1``). ``shared=False``: one
    network per agent, evaluated in one call with stacked weights during rollouts
    (:class:`~mcs.agents.networks.batched.BatchedActors`).
    """

    def __init__(
        self,
        group: AgentGroup,
        kind: str,
        obs_dim: int,
        actor_config: ActorConfig,
        shared: bool,
        one_hot: bool = True,
    ):
        super().__init__()
        self.group_name = group.name
        self.num_agents = n = group.size
        self.obs_dim = obs_dim  # after input features, before the one-hot
        self.act_dim = group.act_dim
        self.kind = kind
        self.shared = bool(shared)
        self.one_hot_dim = n if (self.shared and one_hot and n > 1) else 0
        count = 1 if self.shared else n
        self.networks = nn.ModuleList(
            [make_actor(kind, obs_dim + self.one_hot_dim, group.act_dim, actor_config) for _ in range(count)]
        )
        self.register_buffer("one_hot", torch.eye(n), persistent=False)
        self._batched: BatchedActors | None = None
        self.refresh()

    def __getstate__(self):  # deepcopy / pickle: the stacked copies are rebuilt, not copied
        state = self.__dict__.copy()
        state["_batched"] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.refresh()

    def refresh(self) -> None:
        """Re-stack the per-agent weights after an update (no-op for a shared network)."""
        if not self.shared and self.num_agents > 1:
            if self._batched is None:
                self._batched = BatchedActors(list(self.networks))
            else:
                self._batched.refresh()

    def inputs(self, obs: torch.Tensor, agents: slice | None = None) -> torch.Tensor:
        """Network input for ``obs`` (B, n_sel, obs_dim) of the selected agents (all by default)."""
        if not self.one_hot_dim:
            return obs
        one_hot = self.one_hot if agents is None else self.one_hot[agents]
        return torch.cat([obs, one_hot.expand(obs.shape[0], -1, -1)], dim=-1)

    @torch.no_grad()
    def mean_std(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Rollout/acting: ``obs`` (E, n, obs_dim) -> mean (E, n, act_dim), std (n, act_dim)."""
        E, n = obs.shape[0], self.num_agents
        if self.shared:
            net = self.networks[0]
            mean = net(self.inputs(obs).reshape(E * n, -1)).reshape(E, n, self.act_dim)
            return mean, net.std().expand(n, -1)
        if n == 1:
            net = self.networks[0]
            return net(obs[:, 0]).unsqueeze(1), net.std().unsqueeze(0)
        mean = self._batched(obs.transpose(0, 1).contiguous()).transpose(0, 1)  # (n, E, a) -> (E, n, a)
        return mean, self._batched.std()

    def block_network(self, agents: slice) -> nn.Module:
        """The network that acts for the agents ``agents`` (one update block)."""
        return self.networks[0] if self.shared else self.networks[agents.start]

    def evaluate_block(self, agents: slice, obs: torch.Tensor, actions: torch.Tensor):
        """Training: log-probs and entropies (B, n_sel) of ``actions`` (B, n_sel, act_dim), with grad."""
        B, n_sel = obs.shape[0], obs.shape[1]
        net = self.block_network(agents)
        log_prob, entropy = net.evaluate_actions(
            self.inputs(obs, agents).reshape(B * n_sel, -1), actions.reshape(B * n_sel, -1)
        )
        return log_prob.reshape(B, n_sel), entropy.reshape(B, n_sel)


class HAPPOPolicy:
    """Decentralised policy of all agent groups (see the module docstring).

    ``groups``: the :class:`~mcs.envs.multiagent.AgentGroup` specs; ``actors``: group name ->
    :class:`GroupActors`; ``features``: group name -> input-feature transform (or absent); ``obs_norm``: group
    name -> :class:`RunningMeanStd` (absent when the observations are not normalised); ``meta``: the JSON
    description written with the weights (algorithm, configurations, architecture arguments).
    """

    def __init__(
        self,
        groups,
        actors: dict[str, GroupActors],
        obs_norm: dict[str, RunningMeanStd],
        features: dict[str, UserRelativeFeatures],
        meta: dict,
        seed: int = 0,
    ):
        self.groups = tuple(groups)
        self.actors = actors
        self.obs_norm = obs_norm
        self.features = features
        self.meta = meta
        self.generator = torch.Generator().manual_seed(seed)

    # ---------------------------------------------------------------- acting
    def preprocess(self, name: str, obs: np.ndarray) -> np.ndarray:
        """Input features of group ``name`` (no normalisation)."""
        obs = np.asarray(obs, dtype=np.float32)
        group = self._group(name)
        if obs.ndim != 3 or obs.shape[1:] != (group.size, group.obs_dim):
            raise ValueError(
                f"observations of agent group {name!r} must have shape (E, {group.size}, {group.obs_dim}), "
                f"got {obs.shape}"
            )
        transform = self.features.get(name)
        return transform(obs) if transform is not None else obs

    def normalize(self, name: str, obs: np.ndarray) -> np.ndarray:
        norm = self.obs_norm.get(name)
        return norm.normalize(obs) if norm is not None else obs.astype(np.float32, copy=False)

    @torch.no_grad()
    def sample(
        self, name: str, x: torch.Tensor, deterministic: bool, generator: torch.Generator | None = None
    ):
        """Actions (E, n, act_dim) and their log-probs (E, n) for prepared inputs ``x``."""
        mean, std = self.actors[name].mean_std(x)
        if deterministic:
            actions = mean
        else:
            noise = torch.randn(mean.shape, generator=generator or self.generator)
            actions = mean + std * noise
        return actions, gaussian_log_prob(actions, mean, std.log())

    def act_groups(self, obs: dict[str, np.ndarray], deterministic: bool = True) -> dict[str, np.ndarray]:
        """Group name -> actions (E, n, act_dim) float32 for ``obs`` (group name -> (E, n, obs_dim))."""
        actions = {}
        for group in self.groups:
            if group.name not in obs:
                raise ValueError(f"no observations for agent group {group.name!r}")
            x = torch.from_numpy(self.normalize(group.name, self.preprocess(group.name, obs[group.name])))
            actions[group.name] = self.sample(group.name, x, deterministic)[0].numpy()
        return actions

    def act(self, user_obs, uav_obs, deterministic: bool = True):
        """The policy protocol of :mod:`mcs.envs.evaluate`: (user_actions (E, K, 2 + U),
        uav_actions (E, U, 3 + 2K))."""
        names = [g.name for g in self.groups]
        if names != ["user", "uav"]:
            raise ValueError(
                f"act(user_obs, uav_obs) needs the groups ['user', 'uav'], this policy has {names}"
            )
        actions = self.act_groups({"user": user_obs, "uav": uav_obs}, deterministic)
        return actions["user"], actions["uav"]

    def _group(self, name: str) -> AgentGroup:
        for group in self.groups:
            if group.name == name:
                return group
        raise ValueError(f"no agent group {name!r}; groups are {[g.name for g in self.groups]}")

    def num_parameters(self) -> dict[str, int]:
        """Group name -> trainable actor parameters (all networks of the group)."""
        return {name: sum(p.numel() for p in actors.parameters()) for name, actors in self.actors.items()}

    # ---------------------------------------------------------------- persistence
    def frozen_copy(self) -> HAPPOPolicy:
        """An independent copy (weights and statistics), e.g. a snapshot of a policy in training."""
        actors = {name: copy.deepcopy(group_actors) for name, group_actors in self.actors.items()}
        return HAPPOPolicy(
            self.groups, actors, copy.deepcopy(self.obs_norm), dict(self.features), copy.deepcopy(self.meta)
        )

    def save(self, path) -> None:
        """Write the policy to ``path`` (a torch file readable with ``weights_only=True``)."""
        payload = {
            "format": POLICY_FORMAT,
            "meta": self.meta,
            "groups": [
                {"name": g.name, "agents": list(g.agents), "obs_dim": g.obs_dim, "act_dim": g.act_dim}
                for g in self.groups
            ],
            "actors": {
                name: {
                    "kind": a.kind,
                    "obs_dim": a.obs_dim,
                    "shared": a.shared,
                    "one_hot": a.one_hot_dim > 0,
                    "actor_config": a.networks[0].config.to_dict(),
                    "state_dict": {k: v.clone() for k, v in a.state_dict().items()},
                }
                for name, a in self.actors.items()
            },
            "obs_norm": {name: norm.state_dict() for name, norm in self.obs_norm.items()},
            "features": {name: f.to_dict() for name, f in self.features.items()},
        }
        save_torch_atomic(path, payload)


def load_policy(path) -> HAPPOPolicy:
    """Rebuild the policy written by :meth:`HAPPOPolicy.save`."""
    payload = torch.load(Path(path), weights_only=True)
    if not isinstance(payload, dict) or payload.get("format") != POLICY_FORMAT:
        raise ValueError(f"{path} is not a saved HAPPO policy (format {POLICY_FORMAT})")
    groups = tuple(
        AgentGroup(g["name"], tuple(g["agents"]), g["obs_dim"], g["act_dim"]) for g in payload["groups"]
    )
    by_name = {g.name: g for g in groups}
    actors = {}
    for name, spec in payload["actors"].items():
        config = ActorConfig.from_dict(spec["actor_config"])
        with torch.random.fork_rng():  # the initial weights are overwritten; leave the caller's RNG alone
            group_actors = GroupActors(
                by_name[name], spec["kind"], spec["obs_dim"], config, spec["shared"], spec["one_hot"]
            )
        group_actors.load_state_dict(spec["state_dict"])
        group_actors.refresh()
        actors[name] = group_actors
    obs_norm = {}
    for name, state in payload["obs_norm"].items():
        norm = RunningMeanStd(len(state["mean"]))
        norm.load_state_dict(state)
        obs_norm[name] = norm
    features = {
        name: UserRelativeFeatures(int(f["num_uavs"]), float(f["aspect"]))
        for name, f in payload["features"].items()
    }
    return HAPPOPolicy(groups, actors, obs_norm, features, payload["meta"])
