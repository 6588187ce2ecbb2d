"""The HAPPO trainer (:class:`~mcs.agents.happo.trainer.HAPPOTrainer`): rollouts into a buffer, GAE, the
sequential update of the agent blocks (:class:`~mcs.agents.happo.trainer.AgentBlock`) and the critics' update.
The algorithm is described in :mod:`mcs.agents.happo`'s docstring."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from mcs.agents.buffer import RolloutBuffer, compute_gae
from mcs.agents.happo.checkpoint import to_arrays, to_tensors
from mcs.agents.happo.config import HAPPOConfig, ignored_settings
from mcs.agents.happo.critics import StackedCritics, ValueNorm, distinct_entries
from mcs.agents.policy import GroupActors, HAPPOPolicy, RunningMeanStd
from mcs.core.allocator import keep_freed_memory
from mcs.core.seeds import generator_state, restore_generator
from mcs.envs.multiagent import MultiAgentVecEnv, group_type


def adam(parameters, lr: float, eps: float) -> torch.optim.Optimizer:
    """Adam as the trainer uses it: PyTorch's fused kernel, one pass over all the parameters of a step
    instead of several element-wise operations per parameter tensor (the same update rule)."""
    return torch.optim.Adam(parameters, lr=lr, eps=eps, fused=True)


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
    """HAPPO on a :class:`~mcs.envs.multiagent.MultiAgentVecEnv` (see :mod:`mcs.agents.happo`).

    Args:
        env: the environments (the trainer resets them with ``seed``).
        config: the hyperparameters.
        seed: seeds the network initialisation, the action noise (a ``torch.Generator``), the agent
            permutations and minibatches (a ``numpy`` PCG64 generator) and the environments.
        features: group name -> input-feature transform of the observations (see
            :mod:`mcs.agents.policy`), applied before normalisation.
        meta: a JSON-ready description stored in the policy (algorithm, scenario, ...).

    After :meth:`train_iteration`: ``curves`` (name -> list, one entry per finished episode:
    ``<group>_reward``, the mean over the group's agents of the episode return, and every metric of
    the environment), ``timings`` (per iteration: ``rollout_s``, ``update_s``), ``last_update``
    (the permutation and the factors ``M`` in front of each block, for inspection and tests).
    """

    def __init__(
        self,
        env: MultiAgentVecEnv,
        config: HAPPOConfig,
        seed: int = 0,
        features: dict | None = None,
        meta: dict | None = None,
    ):
        keep_freed_memory()  # big tensors reuse freed heap pages instead of faulting in new ones
        self.env = env
        self.config = config
        self.seed = seed
        self.groups = env.groups
        self.rollout_length = self._check_setup(features)
        self.rng = np.random.Generator(np.random.PCG64(seed))
        self.generator = torch.Generator().manual_seed(seed)
        self.features = dict(features or {})
        # the critics read each quantity of the state once (StackedCritics); all of it where unknown
        self._state_first, state_copies = (
            distinct_entries(env.state_sources) if env.state_sources is not None else (None, None)
        )
        input_dims = {
            g.name: g.obs_dim + (self.features[g.name].extra_dim if g.name in self.features else 0)
            for g in self.groups
        }
        actors = self._build_networks(input_dims, state_copies)
        self._build_policy(actors, input_dims, meta)
        self._build_blocks(actors)
        self.buffer = RolloutBuffer(
            tuple(dataclasses.replace(g, obs_dim=input_dims[g.name]) for g in self.groups),
            env.num_envs,
            self.rollout_length,
            self.critic.num_inputs,
        )
        self.iteration = 0
        self.curves: dict[str, list[float]] = {f"{g.name}_reward": [] for g in self.groups}
        self.curves.update({name: [] for name in env.metric_kinds})
        self._episode_return = {g.name: np.zeros((env.num_envs, g.size)) for g in self.groups}
        self._episode_metric = {name: np.zeros(env.num_envs) for name in env.metric_kinds}
        self._episode_steps = np.zeros(env.num_envs)
        self.timings: list[dict] = []
        self.last_update: dict = {}
        self._obs, self._state = env.reset(seed=seed)

    def _check_setup(self, features: dict | None) -> int:
        """``ValueError`` for settings without effect or features of unknown groups; returns ``T``."""
        T = self.config.rollout_length or self.env.episode_length
        if T is None:
            raise ValueError(
                "HAPPOConfig.rollout_length must be set: the environment has no fixed episode length"
            )
        unused = ignored_settings(self.config, [g.name for g in self.groups])
        if unused:
            raise ValueError("; ".join(unused))
        unknown = sorted(set(features or {}) - {g.name for g in self.groups})
        if unknown:
            raise ValueError(f"features for unknown agent group(s) {unknown}")
        return T

    def _build_networks(self, input_dims: dict[str, int], state_copies) -> dict[str, GroupActors]:
        """The actors of every group and the critics (``self.critic``, on the state's distinct quantities
        where ``state_copies`` says which entries copy which), initialised from ``seed``."""
        config = self.config
        actor_config = config.actor_config()
        with torch.random.fork_rng():
            torch.manual_seed(self.seed)
            actors = {
                g.name: GroupActors(
                    g,
                    config.actor_kind,
                    input_dims[g.name],
                    actor_config,
                    shared=config.shares_network(g.name),
                    one_hot=config.agent_one_hot,
                )
                for g in self.groups
            }
            num_heads = self.env.num_agents if config.critic == "per_agent" else 1
            self.critic = StackedCritics(
                num_heads, self.env.state_dim, config.critic_hidden, copies=state_copies
            )
        self.critic_optimizer = adam(self.critic.parameters(), config.critic_lr, config.adam_eps)
        self.value_norm = ValueNorm(num_heads, config.value_norm_beta) if config.value_norm else None
        return actors

    def _build_policy(
        self, actors: dict[str, GroupActors], input_dims: dict[str, int], meta: dict | None
    ) -> None:
        """The policy (actors and observation normalisers) and the state normaliser."""
        config = self.config
        obs_norm = (
            {g.name: RunningMeanStd(input_dims[g.name], config.obs_clip) for g in self.groups}
            if config.normalize_obs
            else {}
        )
        self.state_norm = (
            RunningMeanStd(self.critic.num_inputs, config.obs_clip) if config.normalize_obs else None
        )
        self.policy = HAPPOPolicy(
            self.groups, actors, obs_norm, self.features, dict(meta or {}), seed=self.seed
        )

    def _build_blocks(self, actors: dict[str, GroupActors]) -> None:
        """The agent blocks with their optimisers (``self.blocks``) and each value head's discount
        (``self.gammas``): agents in group order (per-agent critics) or one shared head."""
        config = self.config
        per_agent = config.critic == "per_agent"
        settings = config.type_settings({group_type(g.name) for g in self.groups})
        self.blocks: list[AgentBlock] = []
        gammas, offset = [], 0
        for g in self.groups:
            group_actors, own = actors[g.name], settings[group_type(g.name)]
            heads = (
                torch.arange(offset, offset + g.size) if per_agent else torch.zeros(g.size, dtype=torch.long)
            )
            spans = [slice(0, g.size)] if group_actors.shared else [slice(j, j + 1) for j in range(g.size)]
            for span in spans:
                network = group_actors.block_network(span)
                optimizer = adam(network.parameters(), own.actor_lr, config.adam_eps)
                self.blocks.append(AgentBlock(g.name, span, heads[span], optimizer))
            gammas += [own.gamma] * g.size
            offset += g.size
        self.gammas = torch.tensor(gammas if per_agent else [config.gamma])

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
        """The critics' input: the state's distinct quantities (all of it where unknown), normalised."""
        if self._state_first is not None:
            state = state[:, self._state_first]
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
                action, log_prob = self.policy.sample(
                    g.name, x, deterministic=False, generator=self.generator
                )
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
                next_values[cut] = (
                    self.value_norm.denormalize(final) if self.value_norm is not None else final
                )
        rewards = buf.agent_rewards() if self.config.critic == "per_agent" else buf.team_rewards()
        return compute_gae(
            rewards, values[:T], next_values, terminal, buf.done, self.gammas, self.config.gae_lambda
        )

    def _minibatches(self, n: int):
        if self.config.num_minibatches == 1:
            return [slice(None)]
        order = torch.from_numpy(self.rng.permutation(n))
        return torch.tensor_split(order, self.config.num_minibatches)

    def _update_block(
        self, block: AgentBlock, factor: torch.Tensor, advantages: torch.Tensor
    ) -> torch.Tensor:
        """Clipped-surrogate epochs of one block; returns its ratio prod_agents pi_new / pi_old (N,)."""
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
        self.last_update = {
            "order": order.tolist(),
            "factors": factors,
            "final_factor": factor,
            "block_s": block_s,
            "critic_s": time.perf_counter() - start,
        }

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
    STATE_KEYS = (
        "iteration",
        "actors",
        "actor_optimizers",
        "critic",
        "critic_optimizer",
        "value_norm",
        "obs_norm",
        "state_norm",
        "numpy_rng",
        "torch_generator",
        "policy_generator",
        "env",
        "obs",
        "state",
        "episode_return",
        "episode_metric",
        "episode_steps",
        "curves",
    )

    def state_dict(self) -> dict:
        """Everything needed to continue training exactly: the networks, optimisers and normalisers, the
        numpy generator (:func:`mcs.core.seeds.generator_state`) and both torch generators, the environments'
        state (``env.state_dict()`` as tensors), the observations and state the next step acts on, the
        unfinished episodes' returns, metrics and lengths, the iteration and the curves. Named tensors,
        ints, floats, strings and lists only: ``torch.load(weights_only=True)`` reads it back. An
        environment that cannot say its state (:class:`~mcs.envs.multiagent.PettingZooVecEnv`) raises
        ``NotImplementedError``."""
        return {
            "iteration": self.iteration,
            "actors": {name: a.state_dict() for name, a in self.policy.actors.items()},
            "actor_optimizers": [b.optimizer.state_dict() for b in self.blocks],
            "critic": self.critic.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "value_norm": self.value_norm.state_dict() if self.value_norm is not None else None,
            "obs_norm": {name: n.state_dict() for name, n in self.policy.obs_norm.items()},
            "state_norm": self.state_norm.state_dict() if self.state_norm is not None else None,
            "numpy_rng": generator_state(self.rng),
            "torch_generator": self.generator.get_state(),
            "policy_generator": self.policy.generator.get_state(),
            "env": to_tensors(self.env.state_dict()),
            "obs": {name: torch.from_numpy(np.array(o)) for name, o in self._obs.items()},
            "state": torch.from_numpy(np.array(self._state)),
            "episode_return": {name: torch.from_numpy(r.copy()) for name, r in self._episode_return.items()},
            "episode_metric": {name: torch.from_numpy(m.copy()) for name, m in self._episode_metric.items()},
            "episode_steps": torch.from_numpy(self._episode_steps.copy()),
            "curves": {name: list(values) for name, values in self.curves.items()},
        }

    def load_state_dict(self, state: dict) -> None:
        """Inverse of :meth:`state_dict`, on a trainer built with the same env kind, config and seed;
        ``ValueError`` names the entries a state without all of them lacks."""
        missing = [key for key in self.STATE_KEYS if key not in state]
        if missing:
            raise ValueError(f"the trainer state has no {', '.join(missing)}")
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
        self.rng = restore_generator(state["numpy_rng"])
        self.generator.set_state(state["torch_generator"])
        self.policy.generator.set_state(state["policy_generator"])
        self.env.load_state_dict(to_arrays(state["env"]))
        self._obs = {name: o.numpy().copy() for name, o in state["obs"].items()}
        self._state = state["state"].numpy().copy()
        self._episode_return = {name: r.numpy().copy() for name, r in state["episode_return"].items()}
        self._episode_metric = {name: m.numpy().copy() for name, m in state["episode_metric"].items()}
        self._episode_steps = state["episode_steps"].numpy().copy()
        self.curves = {name: list(values) for name, values in state["curves"].items()}
