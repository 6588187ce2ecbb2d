"""HAPPO: heterogeneous-agent PPO with the sequential update (Kuba et al. 2022;
book: Modelling decisions, 'The order of the agent updates').

The pieces, HARL-style: the runner (:meth:`HAPPOTrainer.collect`, rollouts of a
:class:`~mcs.multiagent.MultiAgentVecEnv` into a :class:`~mcs.buffer.RolloutBuffer`), the actors
(:class:`~mcs.policy.GroupActors` inside a :class:`~mcs.policy.HAPPOPolicy`), the critics
(:class:`StackedCritics`, with :class:`ValueNorm`) and the update (:meth:`HAPPOTrainer.update`).
Every hyperparameter is a field of :class:`HAPPOConfig`.

One iteration
    1. Roll out ``E`` environments for ``T`` steps with the current stochastic policy.
    2. Values ``V_i(s_t)`` of all critics in one call; GAE per value head (:func:`mcs.buffer.compute_gae`,
       ``delta_t = r_t + gamma V(s_{t+1}) - V(s_t)``: the paper prints ``+ V(s_t)``, an erratum).
    3. Draw a random permutation of the *agent blocks* from the trainer's seeded generator; ``M = 1``
       (``sequential_correction=False`` keeps ``M = 1`` for every block: the blocks' updates no longer
       depend on one another, as in MAPPO's simultaneous update).
       For each block in that order: ``ppo_epochs`` epochs of the clipped surrogate
       ``min(rho A_hat, clip(rho, 1 - eps, 1 + eps) A_hat) * M`` (``rho`` the agent's ratio, ``A_hat`` its
       normalised advantage), minus ``entropy_coef`` times the entropy, gradient-norm clipping and the
       block's own Adam; then ``M <- M * prod_{agents of the block} pi_new(a|o) / pi_old(a|o)`` on the
       stored actions, without gradient (HAPPO's sequential update; the paper's Algorithm 1 nests
       the epochs outside the agents, the theory and the authors' code put the agents outside).
    4. Critics: ``critic_epochs`` epochs of ``0.5 (V(s) - R)^2`` on value-normalised targets.

Agent blocks
    A group whose agents have separate networks contributes one block per agent. A group in
    ``share_actor_types`` has one network (the agent's one-hot index appended to its input) and is a
    single block: its agents are updated together, each sample's surrogate uses that agent's own
    ratio and advantage, and the block's ratio in ``M`` is the product of its agents' ratios (the
    joint policy of the block is the product of its agents' policies).

Critics (``critic``)
    ``"per_agent"`` (the paper): one value network per agent, ``V_i(s)`` on the global state, trained
    on that agent's reward with its agent type's discount. All of them run in one call with stacked
    weights; each is clipped and normalised on its own, exactly as separate networks would be.
    ``"shared"`` (the HAPPO authors' code): one ``V(s)`` on the team reward (the mean reward of all
    agents), discount ``gamma``; every agent gets the same advantage.

The episode end
    The crowdsensing episode has a fixed horizon of N slots and the slot index is part of the state
    (``cfg.state_time_feature``), so its last step is a true end of the task: by default a
    truncation is treated as terminal (no bootstrap; ``bootstrap_truncation=True`` adds
    ``gamma V(s_N)`` for tasks whose time limit is not part of the state).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from mcs.buffer import RolloutBuffer, compute_gae
from mcs.config import check_known_fields
from mcs.multiagent import MultiAgentVecEnv
from mcs.networks import ACTOR_KINDS, INIT_GAINS, ActorConfig
from mcs.policy import GroupActors, HAPPOPolicy, RunningMeanStd

CRITIC_MODES = ("per_agent", "shared")
# Actor sizes of every preset (the paper gives none): one convolution layer of 4 filters keeps a
# CKAN-HAPPO run of the figures' budget within 3 CPU-minutes (the networks' default (8, 16) costs ~3x).
ACTOR_SIZES = {"cnn_channels": (4,)}
# The tuned exploration: initial std 0.5 sigmoid(-1) = 0.134 (the authors' 0.37 learns slower here).
TUNED_ACTOR = {**ACTOR_SIZES, "std_init_logit": -1.0}
# agent type -> suffix of the per-type fields (gamma_users, actor_lr_users, ...); other types use the plain field
TYPE_SUFFIX = {"user": "users", "uav": "uavs"}


@dataclass(frozen=True)
class HAPPOConfig:
    """Every hyperparameter of the trainer. ``HAPPOConfig()`` is the best configuration measured here;
    :meth:`harl` is the HAPPO authors' defaults and :meth:`paper` the paper's architecture (separate
    actors, per-agent critics) with them.

    Measured at the paper scenario, mean-action evaluation on 64 held-out episodes (the heuristic
    processes 1000.8 Mbit per episode): the defaults reach 1061-1067 Mbit with every actor kind
    (3 seeds, 8000 episodes; ``book/results/bench_train.txt``). MLP-HAPPO, seed 0, 4000 episodes:
    ``harl()`` 722, ``paper()`` 843; the defaults with the authors' initial std 0.37 and 5 epochs
    1022; initial std 0.25 / 0.134 1058 / 1057 (and the training curve flattens sooner); 3 instead of 5 epochs -5 Mbit
    at 0.8x the cost; no relative features -32; UAV actor lr 3e-4 -2; user actor lr 2e-3 +5 (more
    violations); agent one-hot and critic width 32 vs 64: no difference.
    """

    # --- actors (book: Modelling decisions, 'The networks')
    actor_kind: str = "ckan"  # mcs.networks.make_actor kind: "ckan", "cnn", "mlp", "cnn-kanmatched"
    actor_overrides: dict = field(default_factory=lambda: dict(TUNED_ACTOR))  # mcs.networks.ActorConfig fields
    share_actor_types: tuple[str, ...] = ("user",)  # agent types with one network for all their agents
    agent_one_hot: bool = False  # a shared network also sees the agent's one-hot index
    user_relative_features: bool = True  # users' actors see (dx, dy, distance) to each UAV (policy-side)
    # --- critics
    critic: str = "per_agent"  # "per_agent" V_i(s) on each agent's reward, or "shared" V(s) on the team reward
    critic_hidden: tuple[int, ...] = (32, 32)
    value_norm: bool = True  # running normalisation of the value targets (HARL's ValueNorm)
    value_norm_beta: float = 0.99999
    # --- rollouts
    num_envs: int = 32  # E parallel environments
    rollout_length: int | None = None  # T steps per iteration; None = the environment's episode length
    normalize_obs: bool = True  # running mean/std normalisation of observations and of the state
    obs_clip: float = 10.0  # normalised inputs clipped to +-obs_clip
    # --- returns
    gamma: float = 0.99  # discount of other agent types and of the shared critic
    gamma_users: float = 0.0  # a user's action affects only its own slot
    gamma_uavs: float = 0.9
    gae_lambda: float = 0.95
    bootstrap_truncation: bool = False  # see the module docstring ("The episode end")
    # --- optimisation
    actor_lr: float = 1e-3  # Adam step of other agent types' actors
    actor_lr_users: float = 1e-3
    actor_lr_uavs: float = 1e-4
    critic_lr: float = 1e-3
    adam_eps: float = 1e-5
    ppo_epochs: int = 3  # epochs of each block's surrogate per iteration (HARL: 5)
    critic_epochs: int = 5
    num_minibatches: int = 1  # minibatches per epoch (over the T * E samples)
    clip_eps: float = 0.2
    entropy_coef: float = 0.0
    max_grad_norm: float = 10.0  # per network (per critic for per-agent critics)
    normalize_advantages: bool = True  # A_hat = (A - mean) / std per agent
    sequential_correction: bool = True  # HAPPO's M <- M * block ratio; False: M = 1 for every block (MAPPO-style)

    _POSITIVE = ("value_norm_beta", "obs_clip", "actor_lr", "actor_lr_users", "actor_lr_uavs", "critic_lr",
                 "adam_eps", "max_grad_norm")
    _UNIT = ("gamma", "gamma_users", "gamma_uavs", "gae_lambda")
    _NON_NEGATIVE = ("clip_eps", "entropy_coef")
    _COUNTS = ("num_envs", "ppo_epochs", "critic_epochs", "num_minibatches")
    _FLAGS = ("agent_one_hot", "user_relative_features", "value_norm", "normalize_obs", "bootstrap_truncation",
              "normalize_advantages", "sequential_correction")

    def __post_init__(self):
        for name in ("share_actor_types", "critic_hidden"):
            value = getattr(self, name)
            if isinstance(value, list):
                object.__setattr__(self, name, tuple(value))
        if isinstance(self.actor_overrides, dict):  # JSON lists back to tuples (ActorConfig's sizes)
            object.__setattr__(self, "actor_overrides", {k: tuple(v) if isinstance(v, list) else v
                                                         for k, v in self.actor_overrides.items()})
        if self.actor_kind not in ACTOR_KINDS:
            raise ValueError(f"HAPPOConfig.actor_kind must be one of {ACTOR_KINDS}, got {self.actor_kind!r}")
        if not isinstance(self.actor_overrides, dict):
            raise ValueError(f"HAPPOConfig.actor_overrides must be a dict, got {self.actor_overrides!r}")
        self.actor_config()  # validates the overrides
        if self.critic not in CRITIC_MODES:
            raise ValueError(f"HAPPOConfig.critic must be one of {CRITIC_MODES}, got {self.critic!r}")
        if not all(isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in self.critic_hidden):
            raise ValueError(f"HAPPOConfig.critic_hidden must be positive ints, got {self.critic_hidden!r}")
        if not all(isinstance(t, str) for t in self.share_actor_types):
            raise ValueError(f"HAPPOConfig.share_actor_types must be agent type names, got {self.share_actor_types!r}")
        for name in self._COUNTS:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"HAPPOConfig.{name} must be a positive integer, got {value!r}")
        length = self.rollout_length
        if length is not None and (isinstance(length, bool) or not isinstance(length, int) or length < 1):
            raise ValueError(f"HAPPOConfig.rollout_length must be None or a positive integer, got {length!r}")
        for name in self._POSITIVE + self._UNIT + self._NON_NEGATIVE:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"HAPPOConfig.{name} must be a finite number, got {value!r}")
            if name in self._POSITIVE and value <= 0:
                raise ValueError(f"HAPPOConfig.{name} must be positive, got {value!r}")
            if name in self._UNIT and not 0.0 <= value <= 1.0:
                raise ValueError(f"HAPPOConfig.{name} must lie in [0, 1], got {value!r}")
            if name in self._NON_NEGATIVE and value < 0:
                raise ValueError(f"HAPPOConfig.{name} must be non-negative, got {value!r}")
        if self.value_norm_beta > 1.0:
            raise ValueError(f"HAPPOConfig.value_norm_beta must be at most 1, got {self.value_norm_beta!r}")
        for name in self._FLAGS:
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"HAPPOConfig.{name} must be a bool, got {getattr(self, name)!r}")

    # --- presets
    @classmethod
    def harl(cls, **changes) -> HAPPOConfig:
        """The HAPPO authors' defaults (HARL): Adam 5e-4 (eps 1e-5), clip 0.2, 5 epochs, gamma 0.99,
        lambda 0.95, entropy 0.01, gradient norm 10, value normalisation, one shared critic on the
        team reward, separate actors, no observation normalisation or extra features."""
        preset = dict(
            actor_overrides=dict(ACTOR_SIZES), share_actor_types=(), user_relative_features=False, critic="shared", critic_hidden=(128, 128),
            normalize_obs=False, gamma=0.99, gamma_users=0.99, gamma_uavs=0.99, gae_lambda=0.95,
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
    def for_type(self, prefix: str, agent_type: str) -> float:
        """The value of the per-type field ``prefix`` (e.g. ``"gamma"``) for ``agent_type``."""
        suffix = TYPE_SUFFIX.get(agent_type)
        return getattr(self, f"{prefix}_{suffix}") if suffix else getattr(self, prefix)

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


class StackedCritics(nn.Module):
    """``H`` independent MLP critics ``state -> hidden... -> 1`` evaluated in one call.

    Weights are stacked along a leading head axis: the first layer is one matmul
    ``(B, S) @ (S, H * h)``, the others batched matmuls. Initialisation per head as
    :class:`mcs.networks.MLP` (orthogonal, gain sqrt(2) for ReLU layers, 1 for the output; zero
    biases). ``forward(state (B, S)) -> (B, H)``.
    """

    def __init__(self, num_heads: int, state_dim: int, hidden: tuple[int, ...] = (64, 64)):
        super().__init__()
        self.num_heads = H = num_heads
        self.state_dim = state_dim
        sizes = (state_dim, *hidden, 1)
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for i in range(len(sizes) - 1):
            gain = 1.0 if i == len(sizes) - 2 else INIT_GAINS["relu"]
            weight = torch.empty(H, sizes[i + 1], sizes[i])
            for h in range(H):
                nn.init.orthogonal_(weight[h], gain=gain)
            self.weights.append(nn.Parameter(weight.transpose(1, 2).contiguous()))  # (H, in, out)
            self.biases.append(nn.Parameter(torch.zeros(H, sizes[i + 1])))

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        B, H = state.shape[0], self.num_heads
        w0, b0 = self.weights[0], self.biases[0]
        x = state @ w0.permute(1, 0, 2).reshape(self.state_dim, -1) + b0.reshape(-1)  # (B, H * h0)
        x = torch.relu(x).reshape(B, H, -1).transpose(0, 1)  # (H, B, h0)
        last = len(self.weights) - 1
        for i in range(1, last + 1):
            x = torch.baddbmm(self.biases[i].unsqueeze(1), x, self.weights[i])
            if i < last:
                x = torch.relu(x)
        return x.squeeze(-1).transpose(0, 1)  # (B, H)

    def clip_grad_norm_per_head(self, max_norm: float) -> torch.Tensor:
        """Clip each head's gradient to norm ``max_norm`` on its own; returns the (H,) norms."""
        H = self.num_heads
        squared = sum(p.grad.reshape(H, -1).pow(2).sum(1) for p in self.parameters())
        norms = squared.sqrt()
        scale = (max_norm / (norms + 1e-6)).clamp(max=1.0)
        for p in self.parameters():
            p.grad.mul_(scale.view((H,) + (1,) * (p.dim() - 1)))
        return norms

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())


class ValueNorm:
    """Running normalisation of value targets per head (HARL's ValueNorm).

    Exponential moving averages of the mean and the mean square with weight ``beta``, debiased;
    variance clamped at 1e-2. The critics predict normalised values.
    """

    def __init__(self, num_heads: int, beta: float = 0.99999, eps: float = 1e-5):
        self.beta = beta
        self.eps = eps
        self.running_mean = torch.zeros(num_heads, dtype=torch.float64)
        self.running_mean_sq = torch.zeros(num_heads, dtype=torch.float64)
        self.debiasing_term = torch.zeros((), dtype=torch.float64)

    def update(self, x: torch.Tensor) -> None:
        """Fold a batch ``x`` (N, H) into the averages."""
        x = x.to(torch.float64)
        w = self.beta
        self.running_mean = w * self.running_mean + (1 - w) * x.mean(0)
        self.running_mean_sq = w * self.running_mean_sq + (1 - w) * (x * x).mean(0)
        self.debiasing_term = w * self.debiasing_term + (1 - w)

    def mean_var(self) -> tuple[torch.Tensor, torch.Tensor]:
        debias = self.debiasing_term.clamp(min=self.eps)
        mean = self.running_mean / debias
        var = (self.running_mean_sq / debias - mean * mean).clamp(min=1e-2)
        return mean.float(), var.float()

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        mean, var = self.mean_var()
        return (x - mean) / var.sqrt()

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        mean, var = self.mean_var()
        return x * var.sqrt() + mean

    def state_dict(self) -> dict:
        return {"running_mean": self.running_mean.clone(), "running_mean_sq": self.running_mean_sq.clone(),
                "debiasing_term": self.debiasing_term.clone()}

    def load_state_dict(self, state: dict) -> None:
        self.running_mean = state["running_mean"].clone()
        self.running_mean_sq = state["running_mean_sq"].clone()
        self.debiasing_term = state["debiasing_term"].clone()


@dataclass
class AgentBlock:
    """Agents updated together in one step of the sequential update (one network, one optimiser)."""

    group: str  # agent group name
    agents: slice  # indices of the block's agents inside the group
    heads: torch.Tensor  # (n_block,) value head of each agent (all 0 for the shared critic)
    optimizer: torch.optim.Optimizer

    @property
    def size(self) -> int:
        return self.agents.stop - self.agents.start


class HAPPOTrainer:
    """HAPPO on a :class:`~mcs.multiagent.MultiAgentVecEnv` (see the module docstring).

    Args:
        env: the environments (the trainer resets them with ``seed``).
        config: the hyperparameters.
        seed: seeds the network initialisation, the action noise (a ``torch.Generator``), the agent
            permutations and minibatches (a ``numpy`` PCG64 generator) and the environments.
        features: group name -> input-feature transform of the observations (see
            :mod:`mcs.policy`), applied before normalisation.
        meta: a JSON-ready description stored in the policy (algorithm, scenario, ...).

    After :meth:`train_iteration`: ``curves`` (name -> list, one entry per finished episode:
    ``<group>_reward``, the mean over the group's agents of the episode return, and every metric of
    the environment), ``timings`` (per iteration: ``rollout_s``, ``update_s``), ``last_update``
    (the permutation and the factors ``M`` in front of each block, for inspection and tests).
    """

    def __init__(self, env: MultiAgentVecEnv, config: HAPPOConfig, seed: int = 0,
                 features: dict | None = None, meta: dict | None = None):
        self.env = env
        self.config = config
        self.seed = seed
        self.groups = env.groups
        E = env.num_envs
        T = config.rollout_length or env.episode_length
        if T is None:
            raise ValueError("HAPPOConfig.rollout_length must be set: the environment has no fixed episode length")
        self.rollout_length = T
        unused = ignored_settings(config, [g.name for g in self.groups])
        if unused:
            raise ValueError("; ".join(unused))
        self.rng = np.random.Generator(np.random.PCG64(seed))
        self.generator = torch.Generator().manual_seed(seed)
        self.features = dict(features or {})
        unknown = sorted(set(self.features) - {g.name for g in self.groups})
        if unknown:
            raise ValueError(f"features for unknown agent group(s) {unknown}")

        actor_config = config.actor_config()
        input_dims = {g.name: g.obs_dim + (self.features[g.name].extra_dim if g.name in self.features else 0)
                      for g in self.groups}
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            actors = {g.name: GroupActors(g, config.actor_kind, input_dims[g.name], actor_config,
                                          shared=g.name in config.share_actor_types or
                                          _type_of(g.name) in config.share_actor_types,
                                          one_hot=config.agent_one_hot)
                      for g in self.groups}
            num_heads = env.num_agents if config.critic == "per_agent" else 1
            self.critic = StackedCritics(num_heads, env.state_dim, config.critic_hidden)
        obs_norm = ({g.name: RunningMeanStd(input_dims[g.name], config.obs_clip) for g in self.groups}
                    if config.normalize_obs else {})
        self.state_norm = RunningMeanStd(env.state_dim, config.obs_clip) if config.normalize_obs else None
        self.policy = HAPPOPolicy(self.groups, actors, obs_norm, self.features, dict(meta or {}), seed=seed)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=config.critic_lr, eps=config.adam_eps)
        self.value_norm = ValueNorm(num_heads, config.value_norm_beta) if config.value_norm else None

        # value heads: agents in group order (per-agent critics) or one shared head; discount per head
        self.blocks: list[AgentBlock] = []
        gammas, offset = [], 0
        for g in self.groups:
            group_actors = actors[g.name]
            heads = (torch.arange(offset, offset + g.size) if config.critic == "per_agent"
                     else torch.zeros(g.size, dtype=torch.long))
            spans = [slice(0, g.size)] if group_actors.shared else [slice(j, j + 1) for j in range(g.size)]
            lr = config.for_type("actor_lr", _type_of(g.name))
            for span in spans:
                network = group_actors.block_network(span)
                optimizer = torch.optim.Adam(network.parameters(), lr=lr, eps=config.adam_eps)
                self.blocks.append(AgentBlock(g.name, span, heads[span], optimizer))
            gammas += [config.for_type("gamma", _type_of(g.name))] * g.size
            offset += g.size
        self.gammas = torch.tensor(gammas if config.critic == "per_agent" else [config.gamma])

        self.buffer = RolloutBuffer(
            tuple(dataclasses.replace(g, obs_dim=input_dims[g.name]) for g in self.groups), E, T, env.state_dim
        )
        self.iteration = 0
        self.curves: dict[str, list[float]] = {f"{g.name}_reward": [] for g in self.groups}
        self.curves.update({name: [] for name in env.metric_kinds})
        self._episode_return = {g.name: np.zeros((E, g.size)) for g in self.groups}
        self._episode_metric = {name: np.zeros(E) for name in env.metric_kinds}
        self._episode_steps = np.zeros(E)
        self.timings: list[dict] = []
        self.last_update: dict = {}
        self._obs, self._state = env.reset(seed=seed)

    # ------------------------------------------------------------------ rollouts
    def _prepare(self, name: str, obs: np.ndarray, update_stats: bool) -> torch.Tensor:
        x = self.policy.preprocess(name, obs)
        norm = self.policy.obs_norm.get(name)
        if norm is not None:
            if update_stats:
                norm.update(x)
            x = norm.normalize(x)
        return torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))

    def _prepare_state(self, state: np.ndarray, update_stats: bool) -> torch.Tensor:
        if self.state_norm is not None:
            if update_stats:
                self.state_norm.update(state)
            state = self.state_norm.normalize(state)
        return torch.from_numpy(np.ascontiguousarray(state, dtype=np.float32))

    @torch.no_grad()
    def collect(self) -> None:
        """Fill the buffer with ``T`` steps of all environments (stochastic actions)."""
        buf = self.buffer
        for t in range(self.rollout_length):
            actions = {}
            for g in self.groups:
                x = self._prepare(g.name, self._obs[g.name], update_stats=True)
                action, log_prob = self.policy.sample(g.name, x, deterministic=False, generator=self.generator)
                buf.obs[g.name][t] = x
                buf.actions[g.name][t] = action
                buf.log_probs[g.name][t] = log_prob
                actions[g.name] = action.numpy()
            buf.states[t] = self._prepare_state(self._state, update_stats=True)
            step = self.env.step(actions)
            for g in self.groups:
                buf.rewards[g.name][t] = torch.from_numpy(step.rewards[g.name])
            buf.terminated[t] = torch.from_numpy(step.terminated)
            buf.truncated[t] = torch.from_numpy(step.truncated)
            if step.done.any():
                buf.final_states[t] = self._prepare_state(step.final_state, update_stats=False)
            self._track(step)
            self._obs, self._state = step.obs, step.state
        buf.states[self.rollout_length] = self._prepare_state(self._state, update_stats=False)

    def _track(self, step) -> None:
        """Accumulate episode returns and metrics; append finished episodes to the curves."""
        for g in self.groups:
            self._episode_return[g.name] += step.rewards[g.name]
        for name in self._episode_metric:
            self._episode_metric[name] += step.metrics[name]
        self._episode_steps += 1
        done = np.flatnonzero(step.done)
        if done.size == 0:
            return
        for g in self.groups:
            self.curves[f"{g.name}_reward"].extend(self._episode_return[g.name][done].mean(axis=1).tolist())
            self._episode_return[g.name][done] = 0.0
        for name, kind in self.env.metric_kinds.items():
            total = self._episode_metric[name][done]
            value = total / self._episode_steps[done] if kind == "mean" else total
            self.curves[name].extend(value.tolist())
            self._episode_metric[name][done] = 0.0
        self._episode_steps[done] = 0

    # ------------------------------------------------------------------ update
    @torch.no_grad()
    def advantages(self) -> tuple[torch.Tensor, torch.Tensor]:
        """GAE advantages and returns (T, E, H) of the buffer, H value heads."""
        buf, T, E = self.buffer, self.rollout_length, self.env.num_envs
        values = self.critic(buf.states.reshape((T + 1) * E, -1)).reshape(T + 1, E, -1)
        if self.value_norm is not None:
            values = self.value_norm.denormalize(values)
        next_values = values[1:].clone()
        terminal = buf.done
        if self.config.bootstrap_truncation:
            terminal = buf.terminated
            cut = buf.truncated
            if cut.any():
                final = self.critic(buf.final_states[cut])
                next_values[cut] = self.value_norm.denormalize(final) if self.value_norm is not None else final
        rewards = buf.agent_rewards() if self.config.critic == "per_agent" else buf.team_rewards()
        return compute_gae(rewards, values[:T], next_values, terminal, buf.done, self.gammas,
                           self.config.gae_lambda)

    def _minibatches(self, n: int):
        if self.config.num_minibatches == 1:
            return [slice(None)]
        order = torch.from_numpy(self.rng.permutation(n))
        return torch.tensor_split(order, self.config.num_minibatches)

    def _update_block(self, block: AgentBlock, factor: torch.Tensor, advantages: torch.Tensor) -> torch.Tensor:
        """Clipped-surrogate epochs of one block; returns the block's ratio prod_agents pi_new / pi_old (N,)."""
        cfg, buf = self.config, self.buffer
        N = self.rollout_length * self.env.num_envs
        group_actors = self.policy.actors[block.group]
        network = group_actors.block_network(block.agents)
        obs = buf.obs[block.group][:, :, block.agents].reshape(N, block.size, -1)
        actions = buf.actions[block.group][:, :, block.agents].reshape(N, block.size, -1)
        old_log_probs = buf.log_probs[block.group][:, :, block.agents].reshape(N, block.size)
        weight = factor.unsqueeze(-1)  # M (N, 1): the earlier blocks' ratios, no gradient
        for _ in range(cfg.ppo_epochs):
            for mb in self._minibatches(N):
                log_probs, entropy = group_actors.evaluate_block(block.agents, obs[mb], actions[mb])
                ratio = torch.exp(log_probs - old_log_probs[mb])
                adv = advantages[mb]
                surrogate = torch.min(ratio * adv, ratio.clamp(1.0 - cfg.clip_eps, 1.0 + cfg.clip_eps) * adv)
                loss = -(weight[mb] * surrogate).mean() - cfg.entropy_coef * entropy.mean()
                block.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(network.parameters(), cfg.max_grad_norm)
                block.optimizer.step()
        with torch.no_grad():
            new_log_probs, _ = group_actors.evaluate_block(block.agents, obs, actions)
            return torch.exp((new_log_probs - old_log_probs).sum(-1))

    def _update_critic(self, returns: torch.Tensor) -> None:
        cfg, buf = self.config, self.buffer
        N = self.rollout_length * self.env.num_envs
        states = buf.states[: self.rollout_length].reshape(N, -1)
        targets = returns.reshape(N, -1)
        if self.value_norm is not None:
            self.value_norm.update(targets)
            targets = self.value_norm.normalize(targets)
        for _ in range(cfg.critic_epochs):
            for mb in self._minibatches(N):
                values = self.critic(states[mb])
                loss = 0.5 * (values - targets[mb]).pow(2).mean(0).sum()  # each head its own mean loss
                self.critic_optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.critic.clip_grad_norm_per_head(cfg.max_grad_norm)
                self.critic_optimizer.step()

    def update(self) -> None:
        """The sequential actor update in a fresh random block order, then the critics."""
        advantages, returns = self.advantages()
        N = self.rollout_length * self.env.num_envs
        advantages = advantages.reshape(N, -1)
        order = self.rng.permutation(len(self.blocks))
        factor = torch.ones(N)
        factors, block_s = [], []
        for index in order:
            start = time.perf_counter()
            block = self.blocks[index]
            adv = advantages[:, block.heads]  # (N, n_block): each agent's own advantage
            if self.config.normalize_advantages:
                adv = (adv - adv.mean(0)) / (adv.std(0) + 1e-8)
            factors.append(factor)
            ratio = self._update_block(block, factor, adv)
            if self.config.sequential_correction:
                factor = factor * ratio  # M <- M * block ratio (detached)
            block_s.append(time.perf_counter() - start)
        start = time.perf_counter()
        self._update_critic(returns)
        for group_actors in self.policy.actors.values():
            group_actors.refresh()
        self.last_update = {"order": order.tolist(), "factors": factors, "final_factor": factor,
                            "block_s": block_s, "critic_s": time.perf_counter() - start}

    def train_iteration(self) -> None:
        """One rollout and one update."""
        start = time.perf_counter()
        self.collect()
        middle = time.perf_counter()
        self.update()
        self.iteration += 1
        self.timings.append({"rollout_s": middle - start, "update_s": time.perf_counter() - middle})

    @property
    def episodes_done(self) -> int:
        first = f"{self.groups[0].name}_reward"
        return len(self.curves[first])

    def snapshot(self) -> HAPPOPolicy:
        """An independent copy of the current policy (mean actions by default)."""
        return self.policy.frozen_copy()

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        """Everything needed to continue training exactly (torch-saveable, ``weights_only`` safe)."""
        return {
            "iteration": self.iteration,
            "actors": {name: a.state_dict() for name, a in self.policy.actors.items()},
            "actor_optimizers": [b.optimizer.state_dict() for b in self.blocks],
            "critic": self.critic.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "value_norm": self.value_norm.state_dict() if self.value_norm is not None else None,
            "obs_norm": {name: n.state_dict() for name, n in self.policy.obs_norm.items()},
            "state_norm": self.state_norm.state_dict() if self.state_norm is not None else None,
            "numpy_rng": self.rng.bit_generator.state,
            "torch_generator": self.generator.get_state(),
            "policy_generator": self.policy.generator.get_state(),
            "env": torch.frombuffer(bytearray(self.env.get_state()), dtype=torch.uint8),
            "obs": {name: torch.from_numpy(np.array(o)) for name, o in self._obs.items()},
            "state": torch.from_numpy(np.array(self._state)),
            "episode_return": {name: torch.from_numpy(r.copy()) for name, r in self._episode_return.items()},
            "episode_metric": {name: torch.from_numpy(m.copy()) for name, m in self._episode_metric.items()},
            "episode_steps": torch.from_numpy(self._episode_steps.copy()),
            "curves": {name: list(values) for name, values in self.curves.items()},
        }

    def load_state_dict(self, state: dict) -> None:
        """Inverse of :meth:`state_dict` (on a trainer built with the same env kind, config and seed)."""
        self.iteration = int(state["iteration"])
        for name, actor_state in state["actors"].items():
            self.policy.actors[name].load_state_dict(actor_state)
            self.policy.actors[name].refresh()
        for block, opt_state in zip(self.blocks, state["actor_optimizers"], strict=True):
            block.optimizer.load_state_dict(opt_state)
        self.critic.load_state_dict(state["critic"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        if self.value_norm is not None:
            self.value_norm.load_state_dict(state["value_norm"])
        for name, norm_state in state["obs_norm"].items():
            self.policy.obs_norm[name].load_state_dict(norm_state)
        if self.state_norm is not None:
            self.state_norm.load_state_dict(state["state_norm"])
        self.rng.bit_generator.state = state["numpy_rng"]
        self.generator.set_state(state["torch_generator"])
        self.policy.generator.set_state(state["policy_generator"])
        self.env.set_state(state["env"].numpy().tobytes())
        self._obs = {name: o.numpy().copy() for name, o in state["obs"].items()}
        self._state = state["state"].numpy().copy()
        self._episode_return = {name: r.numpy().copy() for name, r in state["episode_return"].items()}
        self._episode_metric = {name: m.numpy().copy() for name, m in state["episode_metric"].items()}
        self._episode_steps = state["episode_steps"].numpy().copy()
        self.curves = {name: list(values) for name, values in state["curves"].items()}


def ignored_settings(config: HAPPOConfig, group_names: list[str]) -> list[str]:
    """Why each field that ``config`` changes from its default would have no effect on the agent
    groups ``group_names`` (empty: every change matters). A changed value that equals the value in
    effect (as in the :meth:`HAPPOConfig.harl` preset) is no mistake and is not reported."""
    default = HAPPOConfig()
    types = sorted({_type_of(name) for name in group_names})
    suffixed = all(t in TYPE_SUFFIX for t in types)
    out = []

    def changed(name):
        return getattr(config, name) != getattr(default, name)

    def in_effect(prefix):
        return {f"{prefix}_{TYPE_SUFFIX[t]}": getattr(config, f"{prefix}_{TYPE_SUFFIX[t]}") for t in types}

    for prefix in ("actor_lr", "gamma"):
        if prefix == "gamma" and config.critic == "shared":
            continue  # the shared critic discounts with gamma
        used = in_effect(prefix) if suffixed else {}
        if suffixed and changed(prefix) and any(v != getattr(config, prefix) for v in used.values()):
            names = ", ".join(f"{k} = {v}" for k, v in used.items())
            out.append(f"HAPPOConfig.{prefix} = {getattr(config, prefix)} has no effect on agents of types "
                       f"{types}: {names} take effect")
    if config.critic == "shared":
        for t in types:
            name = f"gamma_{TYPE_SUFFIX[t]}" if t in TYPE_SUFFIX else None
            if name and changed(name) and getattr(config, name) != config.gamma:
                out.append(f"HAPPOConfig.{name} = {getattr(config, name)} has no effect with critic='shared': "
                           f"the shared critic discounts with gamma = {config.gamma}")
    if changed("agent_one_hot") and not any(n in config.share_actor_types or _type_of(n) in config.share_actor_types
                                            for n in group_names):
        out.append("HAPPOConfig.agent_one_hot has no effect: no agent type shares a network "
                   f"(share_actor_types = {config.share_actor_types})")
    for name, switch in (("value_norm_beta", "value_norm"), ("obs_clip", "normalize_obs")):
        if changed(name) and not getattr(config, switch):
            out.append(f"HAPPOConfig.{name} has no effect with {switch}=False")
    return out


def _type_of(group_name: str) -> str:
    """Agent type of a group name (``"agent[3x2]"`` -> ``"agent"``)."""
    return group_name.split("[", 1)[0]
