"""The Gaussian policy of one agent (:class:`~mcs.agents.networks.actor.Actor`) and
:func:`~mcs.agents.networks.actor.make_actor`, which builds one of each kind.

The mean comes from a trunk and a head (:mod:`mcs.agents.networks.layers`); the standard deviation is one
learned vector per actor, independent of the state.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from mcs.agents.networks.config import (
    ACTOR_KINDS,
    ActorConfig,
    count_parameters,
    kan_head_num_parameters,
    kan_matched_hidden,
    register_actor_kind,
)
from mcs.agents.networks.layers import MLP, CNNTrunk, KANHead
from mcs.core.validation import POSITIVE_INT, check

HALF_LOG_TWO_PI = 0.5 * math.log(2.0 * math.pi)


def gaussian_log_prob(actions: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log N(actions; mean, diag(exp(log_std))^2) summed over the last (action) dimension.

    ``sum_d [-(a_d - mu_d)^2 / (2 sigma_d^2) - log sigma_d - log(2 pi)/2]``, the value of
    ``Normal(mean, std).log_prob(actions).sum(-1)`` written out: ``log_std`` (act_dim,) or
    (n, act_dim) is state-independent, so its terms are summed once instead of per sample, and no
    distribution object (with its argument checks) is built in the update's inner loop.
    """
    scaled = (actions - mean) * torch.exp(-log_std)
    constant = log_std.sum(-1) + mean.shape[-1] * HALF_LOG_TWO_PI
    return -0.5 * scaled.pow(2).sum(-1) - constant


def _check_last_dim(owner: str, name: str, x: torch.Tensor, expected: int) -> None:
    if x.dim() < 1 or x.shape[-1] != expected:
        raise ValueError(f"{owner}: {name} last dimension expected {expected}, got shape {tuple(x.shape)}")


class Actor(nn.Module):
    """Gaussian policy: ``trunk`` -> ``head`` gives the mean; state-independent std.

    ``std_logit`` is theta of std = std_scale * sigmoid(theta) (one value per action dimension).
    """

    def __init__(
        self, kind: str, obs_dim: int, act_dim: int, trunk: nn.Module, head: nn.Module, config: ActorConfig
    ):
        super().__init__()
        self.kind = kind
        self.obs_dim = obs_dim
        self.act_dim = act_dim
        self.config = config
        self.trunk = trunk
        self.head = head
        self.std_logit = nn.Parameter(torch.full((act_dim,), float(config.std_init_logit)))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """``obs`` (B, obs_dim) (any leading dims) -> Gaussian mean (B, act_dim)."""
        _check_last_dim(f"{self.kind} actor", "obs", obs, self.obs_dim)
        lead = obs.shape[:-1]
        mean = self.head(self.trunk(obs.reshape(-1, self.obs_dim)))
        if self.config.tanh_mean:
            mean = torch.tanh(mean)
        return mean.reshape(lead + (self.act_dim,))

    def std(self) -> torch.Tensor:
        """(act_dim,) standard deviation, std_scale * sigmoid(theta)."""
        return self.config.std_scale * torch.sigmoid(self.std_logit)

    def log_std(self) -> torch.Tensor:
        """(act_dim,) log standard deviation."""
        return math.log(self.config.std_scale) + nn.functional.logsigmoid(self.std_logit)

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Normal:
        """Independent Normal per action dimension, batch shape (B, act_dim)."""
        mean = self(obs)
        return torch.distributions.Normal(mean, self.std().expand_as(mean))

    def log_prob(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """log pi(actions | obs), summed over action dimensions: (B,)."""
        _check_last_dim(f"{self.kind} actor", "actions", actions, self.act_dim)
        return gaussian_log_prob(actions, self(obs), self.log_std())

    def evaluate_actions(self, obs: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(log_prob (B,), entropy (B,)) with one forward pass (the PPO update)."""
        _check_last_dim(f"{self.kind} actor", "actions", actions, self.act_dim)
        log_prob = gaussian_log_prob(actions, self(obs), self.log_std())
        return log_prob, self.entropy().expand(log_prob.shape)

    def entropy(self, obs: torch.Tensor | None = None) -> torch.Tensor:
        """Entropy summed over action dimensions; the std is state-independent, so it is a scalar,
        expanded to (B,) when ``obs`` (B, obs_dim) is given."""
        value = (0.5 + 0.5 * math.log(2.0 * math.pi) + self.log_std()).sum()
        if obs is None:
            return value
        _check_last_dim(f"{self.kind} actor", "obs", obs, self.obs_dim)
        return value.expand(obs.shape[:-1])

    def num_parameters(self, part: str = "all") -> int:
        """Trainable parameters: part in {"all", "trunk", "head", "std"}."""
        parts = {"trunk": self.trunk, "head": self.head}
        if part == "all":
            return count_parameters(self)
        if part == "std":
            return self.std_logit.numel()
        if part not in parts:
            raise ValueError(
                f"num_parameters part must be one of ('all', 'trunk', 'head', 'std'), got {part!r}"
            )
        return count_parameters(parts[part])

    def parameter_counts(self) -> dict[str, int]:
        """{"trunk", "head", "std", "all"} -> parameter count."""
        return {p: self.num_parameters(p) for p in ("trunk", "head", "std", "all")}


def make_actor(kind: str, obs_dim: int, act_dim: int, config: ActorConfig | None = None) -> Actor:
    """Build an actor of ``kind`` (a name of :data:`~mcs.agents.networks.config.ACTOR_KINDS`) for observations
    of ``obs_dim`` numbers and actions of ``act_dim``."""
    if kind not in ACTOR_KINDS:
        raise ValueError(f"actor kind must be one of {tuple(ACTOR_KINDS)}, got {kind!r}")
    check("obs_dim", obs_dim, POSITIVE_INT)
    check("act_dim", act_dim, POSITIVE_INT)
    config = ActorConfig() if config is None else config
    trunk, head = ACTOR_KINDS[kind](obs_dim, act_dim, config)
    return Actor(kind, obs_dim, act_dim, trunk, head, config)


@register_actor_kind("mlp")
def _mlp(obs_dim: int, act_dim: int, config: ActorConfig) -> tuple[nn.Module, nn.Module]:
    """No trunk; an MLP head on the observation (chapter 7)."""
    head = MLP(obs_dim, config.mlp_hidden, act_dim, config.activation, output_gain=config.output_init_scale)
    return nn.Identity(), head


@register_actor_kind("cnn")
def _cnn(obs_dim: int, act_dim: int, config: ActorConfig) -> tuple[nn.Module, nn.Module]:
    """The 1-D convolution trunk and an MLP head (chapter 7)."""
    trunk = CNNTrunk(obs_dim, config.cnn_channels, config.cnn_kernel_size, config.activation)
    head = MLP(
        trunk.out_features,
        config.cnn_head_hidden,
        act_dim,
        config.activation,
        output_gain=config.output_init_scale,
    )
    return trunk, head


@register_actor_kind("ckan")
def _ckan(obs_dim: int, act_dim: int, config: ActorConfig) -> tuple[nn.Module, nn.Module]:
    """The convolution trunk and a KAN head: the paper's CKAN (chapter 7)."""
    trunk = CNNTrunk(obs_dim, config.cnn_channels, config.cnn_kernel_size, config.activation)
    head = KANHead(
        trunk.out_features,
        act_dim,
        config.kan_bottleneck,
        config.kan_grid_size,
        config.kan_spline_order,
        init_scale=config.output_init_scale,
        basis=config.kan_basis,
    )
    return trunk, head


@register_actor_kind("cnn-kanmatched")
def _cnn_kanmatched(obs_dim: int, act_dim: int, config: ActorConfig) -> tuple[nn.Module, nn.Module]:
    """The convolution trunk and an MLP head with as many parameters as the KAN head (chapter 7)."""
    trunk = CNNTrunk(obs_dim, config.cnn_channels, config.cnn_kernel_size, config.activation)
    features = trunk.out_features
    target = kan_head_num_parameters(
        features, act_dim, config.kan_bottleneck, config.kan_grid_size, config.kan_spline_order
    )
    head = MLP(
        features,
        (kan_matched_hidden(features, act_dim, target),),
        act_dim,
        config.activation,
        output_gain=config.output_init_scale,
    )
    return trunk, head
