"""Many actors of one architecture evaluated in one vectorised call
(:class:`~mcs.agents.networks.batched.BatchedActors`, rollouts)."""

from __future__ import annotations

import copy

import torch
from torch.func import functional_call, stack_module_state, vmap

from mcs.agents.networks.actor import Actor, gaussian_log_prob


class BatchedActors:
    """A actors of one architecture evaluated in one call, with stacked weights (rollouts).

    ``torch.func.stack_module_state`` stacks the actors' parameters along a new leading agent
    dimension and ``vmap(functional_call)`` runs the shared architecture once over it. The stacked
    tensors are copies: call :meth:`refresh` after the actors' parameters change (after each
    update). Inference only (runs under ``torch.no_grad``); train through the actors themselves.
    """

    def __init__(self, actors: list[Actor]):
        actors = list(actors)
        if not actors:
            raise ValueError("BatchedActors needs at least one actor, got 0")
        first = actors[0]
        shapes = {name: p.shape for name, p in first.named_parameters()}
        for i, actor in enumerate(actors):
            if not isinstance(actor, Actor):
                raise ValueError(f"BatchedActors actor {i}: expected an Actor, got {type(actor).__name__}")
            if (actor.kind, actor.obs_dim, actor.act_dim, actor.config) != (
                first.kind,
                first.obs_dim,
                first.act_dim,
                first.config,
            ) or {n: p.shape for n, p in actor.named_parameters()} != shapes:
                raise ValueError(
                    f"BatchedActors actor {i}: architecture ({actor.kind}, obs {actor.obs_dim}, "
                    f"act {actor.act_dim}) differs from actor 0 ({first.kind}, obs {first.obs_dim}, "
                    f"act {first.act_dim}) or from its config/parameter shapes"
                )
        self.actors = actors
        self.num_actors = len(actors)
        self.obs_dim = first.obs_dim
        self.act_dim = first.act_dim
        self.config = first.config
        self._template = copy.deepcopy(first).to("meta")
        self._batched_forward = vmap(self._call_one, in_dims=(0, 0, 0))
        self.refresh()

    def _call_one(self, params, buffers, obs):
        return functional_call(self._template, (params, buffers), (obs,))

    def refresh(self) -> None:
        """Re-stack the actors' current parameters (call after every optimiser step)."""
        with torch.no_grad():
            params, buffers = stack_module_state(self.actors)
        self._params = {k: v.detach() for k, v in params.items()}
        self._buffers = {k: v.detach() for k, v in buffers.items()}

    @torch.no_grad()
    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """``obs`` (A, B, obs_dim) -> means (A, B, act_dim)."""
        if obs.dim() != 3 or obs.shape[0] != self.num_actors or obs.shape[-1] != self.obs_dim:
            raise ValueError(
                f"BatchedActors obs: expected shape ({self.num_actors}, B, {self.obs_dim}), "
                f"got {tuple(obs.shape)}"
            )
        return self._batched_forward(self._params, self._buffers, obs)

    __call__ = forward

    @torch.no_grad()
    def std(self) -> torch.Tensor:
        """(A, act_dim) standard deviations."""
        return self.config.std_scale * torch.sigmoid(self._params["std_logit"])

    @torch.no_grad()
    def log_prob(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """(A, B) log-probabilities of ``actions`` (A, B, act_dim), summed over action dims."""
        mean = self.forward(obs)
        if actions.shape != mean.shape:
            raise ValueError(
                f"BatchedActors actions: expected shape {tuple(mean.shape)}, got {tuple(actions.shape)}"
            )
        return gaussian_log_prob(actions, mean, self.std().log().unsqueeze(1))

    @torch.no_grad()
    def sample(
        self, obs: torch.Tensor, generator: torch.Generator | None = None, deterministic: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(actions (A, B, act_dim), log_probs (A, B)); ``deterministic`` returns the means."""
        mean = self.forward(obs)
        std = self.std().unsqueeze(1)  # (A, 1, act_dim), broadcast over the batch
        if deterministic:
            actions = mean
        else:
            noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
            actions = mean + std * noise
        return actions, gaussian_log_prob(actions, mean, std.log())
