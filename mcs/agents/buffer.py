"""Rollout storage and generalised advantage estimation (GAE) for the HAPPO trainer.

One rollout is ``T`` steps of ``E`` environments. Per agent group the buffer holds the
(normalised) observations the actors saw, the sampled actions and their log-probabilities under
the rollout policy, and the rewards; for the critics it holds the global states ``s_0 .. s_T`` and,
where an episode ended, the state that ended it. Everything is preallocated once as float32
tensors with a leading time axis and filled in place.

GAE, with the paper's sign corrected
(book: Errata, 'E11. The advantage estimator adds the value it should subtract')::

    delta_t = r_t + gamma * (1 - terminal_t) * V(s'_t) - V(s_t)
    A_t     = delta_t + gamma * lambda * (1 - done_t) * A_{t+1},     A_T = 0
    R_t     = A_t + V(s_t)                                      (the critic's target)

where ``s'_t`` is the state after step ``t`` (the final state of the episode when step ``t`` ended
it), ``terminal_t`` says whether ``V(s'_t)`` is dropped (a true terminal, or a truncation treated as
terminal) and ``done_t`` cuts the lambda-chain at every episode boundary.
"""

from __future__ import annotations

import torch

from mcs.envs.multiagent import AgentGroup


def compute_gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    next_values: torch.Tensor,
    terminal: torch.Tensor,
    done: torch.Tensor,
    gamma: torch.Tensor | float,
    gae_lambda: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Advantages and lambda-returns, see the module docstring.

    Args:
        rewards, values, next_values: (T, E, A) rewards r_t, V(s_t) and V(s'_t) for A value heads.
        terminal: (T, E) bool/float, 1 where V(s'_t) is not bootstrapped.
        done: (T, E) bool/float, 1 where step t ended an episode.
        gamma: discount, a float or an (A,) tensor (one per value head, e.g. per agent type).
        gae_lambda: lambda in [0, 1].

    Returns:
        (advantages, returns), both (T, E, A).
    """
    if rewards.shape != values.shape or rewards.shape != next_values.shape or rewards.dim() != 3:
        raise ValueError(
            f"rewards, values and next_values must share one (T, E, A) shape, got {tuple(rewards.shape)}, "
            f"{tuple(values.shape)}, {tuple(next_values.shape)}"
        )
    T = rewards.shape[0]
    gamma = torch.as_tensor(gamma, dtype=rewards.dtype)
    keep_value = (1.0 - terminal.to(rewards.dtype)).unsqueeze(-1)  # (T, E, 1)
    keep_chain = (1.0 - done.to(rewards.dtype)).unsqueeze(-1)
    deltas = rewards + gamma * keep_value * next_values - values
    advantages = torch.empty_like(rewards)
    running = torch.zeros_like(rewards[0])
    decay = gamma * gae_lambda
    for t in range(T - 1, -1, -1):
        running = deltas[t] + decay * keep_chain[t] * running
        advantages[t] = running
    return advantages, advantages + values


class RolloutBuffer:
    """Preallocated storage of one rollout (see the module docstring).

    Attributes (``T`` steps, ``E`` environments, ``n_g`` agents and sizes of group ``g``):
    ``obs[g] (T, E, n_g, obs_dim)``, ``actions[g] (T, E, n_g, act_dim)``, ``log_probs[g] (T, E, n_g)``,
    ``rewards[g] (T, E, n_g)``, ``states (T + 1, E, state_dim)`` (``states[T]`` is the state after
    the last step), ``final_states (T, E, state_dim)`` (valid where ``done``), ``terminated`` and
    ``truncated (T, E)`` bool.
    """

    def __init__(self, groups: tuple[AgentGroup, ...], num_envs: int, length: int, state_dim: int):
        self.groups = groups
        self.num_envs = num_envs
        self.length = T = length
        E = num_envs
        self.obs = {g.name: torch.zeros(T, E, g.size, g.obs_dim) for g in groups}
        self.actions = {g.name: torch.zeros(T, E, g.size, g.act_dim) for g in groups}
        self.log_probs = {g.name: torch.zeros(T, E, g.size) for g in groups}
        self.rewards = {g.name: torch.zeros(T, E, g.size) for g in groups}
        self.states = torch.zeros(T + 1, E, state_dim)
        self.final_states = torch.zeros(T, E, state_dim)
        self.terminated = torch.zeros(T, E, dtype=torch.bool)
        self.truncated = torch.zeros(T, E, dtype=torch.bool)

    @property
    def done(self) -> torch.Tensor:
        return self.terminated | self.truncated

    def team_rewards(self) -> torch.Tensor:
        """(T, E, 1): the mean reward over all agents (the shared critic's reward)."""
        total = sum(self.rewards[g.name].sum(-1) for g in self.groups)
        count = sum(g.size for g in self.groups)
        return (total / count).unsqueeze(-1)

    def agent_rewards(self) -> torch.Tensor:
        """(T, E, A): every agent's reward, groups in order (the per-agent critics' rewards)."""
        return torch.cat([self.rewards[g.name] for g in self.groups], dim=-1)
