"""Actors and critics of CKAN-, CNN- and MLP-HAPPO (book: Modelling decisions, 'The networks').

Actors (built by :func:`make_actor`) map an observation ``(B, obs_dim)`` to the mean ``(B, act_dim)``
of a diagonal Gaussian policy in the raw action units; the environment clips actions to [-1, 1].
The mean is left unsquashed by default, as in the HAPPO authors' code (``ActorConfig.tanh_mean``
squashes it instead); the last layer starts near zero, so the first policy's mean is about 0.
The standard deviation is one learned vector per actor, independent of the state:
``std = 0.5 * sigmoid(theta)`` with ``theta`` starting at 1, i.e. std ~ 0.3655.

Kinds:

* ``"mlp"``: MLP obs -> 64 -> 64 -> act (no trunk).
* ``"cnn"``: :class:`CNNTrunk` (1-D CNN over the observation as a 1-channel signal) + MLP head
  features -> 64 -> 64 -> act.
* ``"ckan"``: the same trunk + :class:`KANHead`: linear bottleneck to 16 features, tanh(LayerNorm),
  one :class:`~mcs.kan.KANLayer` 16 -> act. The bottleneck and LayerNorm count as head parameters.
* ``"cnn-kanmatched"``: the same trunk + MLP head features -> h -> act, with ``h`` chosen so the
  head's parameter count matches the KAN head's (within 5% for every obs/act size; see
  :func:`kan_matched_hidden`).

:class:`BatchedActors` evaluates many actors of one architecture in one vectorised call (rollouts).
The KAN layer and its bases live in :mod:`mcs.kan` and are re-exported here, beside the networks
built from them.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass

import torch
from torch import nn
from torch.func import functional_call, stack_module_state, vmap

from mcs.config import check_known_fields
from mcs.kan import KAN_BASIS_MODES, KANLayer, bspline_basis, bspline_basis_closed_form

__all__ = [
    "ACTOR_KINDS", "ActorConfig", "Actor", "BatchedActors", "CNNTrunk", "KANHead", "KANLayer", "MLP",
    "bspline_basis", "bspline_basis_closed_form", "count_parameters", "kan_head_num_parameters",
    "kan_matched_hidden", "make_actor",
]

ACTOR_KINDS = ("mlp", "cnn", "ckan", "cnn-kanmatched")
ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "silu": nn.SiLU}
INIT_GAINS = {"relu": math.sqrt(2.0), "tanh": 5.0 / 3.0, "silu": 1.0}


def _is_int(value) -> bool:
    """An int and not a bool (``True`` is an int in Python, never a size)."""
    return isinstance(value, int) and not isinstance(value, bool)


@dataclass(frozen=True)
class ActorConfig:
    """Sizes and initialisation of the actors. Every field is validated."""

    mlp_hidden: tuple[int, ...] = (64, 64)  # "mlp" actor: obs -> 64 -> 64 -> act
    cnn_channels: tuple[int, ...] = (8, 16)  # Conv1d output channels, one entry per layer
    cnn_kernel_size: int = 3  # odd; "same" padding keeps the length = obs_dim
    cnn_head_hidden: tuple[int, ...] = (64, 64)  # "cnn" actor's MLP head after the trunk
    kan_bottleneck: int = 16  # "ckan": linear features -> 16 before tanh(LayerNorm) and the KAN
    kan_grid_size: int = 5  # G intervals over [-1, 1]
    kan_spline_order: int = 3  # cubic; G + 3 bases per input
    kan_basis: str = "dense"  # KANLayer fast path: "dense" (scatter + matmul) or "gather"
    activation: str = "relu"  # hidden activation of the CNN trunk and the MLPs
    output_init_scale: float = 0.01  # gain of the last layer (near zero: first policy ~ its mean)
    std_scale: float = 0.5  # std = std_scale * sigmoid(theta)
    std_init_logit: float = 1.0  # theta at init: std = 0.5 sigmoid(1) = 0.3655
    tanh_mean: bool = False  # squash the mean with tanh (default: raw mean, the env clips)

    def __post_init__(self):
        for name in ("mlp_hidden", "cnn_channels", "cnn_head_hidden"):
            value = getattr(self, name)
            if isinstance(value, list):
                object.__setattr__(self, name, tuple(value))
                value = tuple(value)
            if not isinstance(value, tuple) or not all(_is_int(v) and v >= 1 for v in value):
                raise ValueError(f"ActorConfig.{name} must be a tuple of positive ints, got {value!r}")
        if not self.cnn_channels:
            raise ValueError("ActorConfig.cnn_channels must have at least one layer, got ()")
        k = self.cnn_kernel_size
        if not _is_int(k) or k < 1 or k % 2 == 0:
            raise ValueError(f"ActorConfig.cnn_kernel_size must be a positive odd int, got {k!r}")
        for name in ("kan_bottleneck", "kan_grid_size"):
            value = getattr(self, name)
            if not _is_int(value) or value < 1:
                raise ValueError(f"ActorConfig.{name} must be a positive int, got {value!r}")
        if not _is_int(self.kan_spline_order) or self.kan_spline_order < 0:
            raise ValueError(
                f"ActorConfig.kan_spline_order must be a non-negative int, got {self.kan_spline_order!r}"
            )
        if self.kan_basis not in KAN_BASIS_MODES:
            raise ValueError(f"ActorConfig.kan_basis must be one of {KAN_BASIS_MODES}, got {self.kan_basis!r}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(
                f"ActorConfig.activation must be one of {tuple(ACTIVATIONS)}, got {self.activation!r}"
            )
        for name in ("output_init_scale", "std_scale"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"ActorConfig.{name} must be a positive finite number, got {value!r}")
        if not math.isfinite(self.std_init_logit):
            raise ValueError(f"ActorConfig.std_init_logit must be finite, got {self.std_init_logit!r}")
        if not isinstance(self.tanh_mean, bool):
            raise ValueError(f"ActorConfig.tanh_mean must be a bool, got {self.tanh_mean!r}")

    @property
    def initial_std(self) -> float:
        """std_scale * sigmoid(std_init_logit) (0.3655 by default)."""
        return self.std_scale / (1.0 + math.exp(-self.std_init_logit))

    def to_dict(self) -> dict:
        """Plain dict (JSON-friendly: tuples become lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict) -> ActorConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise ValueError."""
        check_known_fields(cls, data)
        return cls(**data)


def count_parameters(module: nn.Module) -> int:
    """Number of trainable numbers in ``module``."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def _check_positive_int(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive int, got {value!r}")


def _check_last_dim(owner: str, name: str, x: torch.Tensor, expected: int) -> None:
    if x.dim() < 1 or x.shape[-1] != expected:
        raise ValueError(f"{owner}: {name} last dimension expected {expected}, got shape {tuple(x.shape)}")


class MLP(nn.Module):
    """Fully connected network ``in -> hidden... -> out``.

    Orthogonal weights (gain of the activation for hidden layers, ``output_gain`` for the last
    layer), zero biases, as in the HAPPO authors' code.
    """

    def __init__(
        self,
        in_features: int,
        hidden_sizes: tuple[int, ...],
        out_features: int,
        activation: str = "relu",
        output_gain: float = 1.0,
    ):
        super().__init__()
        _check_positive_int("MLP in_features", in_features)
        _check_positive_int("MLP out_features", out_features)
        if activation not in ACTIVATIONS:
            raise ValueError(f"MLP activation must be one of {tuple(ACTIVATIONS)}, got {activation!r}")
        for h in hidden_sizes:
            _check_positive_int("MLP hidden size", h)
        self.in_features = in_features
        self.out_features = out_features
        sizes = (in_features, *hidden_sizes, out_features)
        layers: list[nn.Module] = []
        for i in range(len(sizes) - 1):
            linear = nn.Linear(sizes[i], sizes[i + 1])
            last = i == len(sizes) - 2
            nn.init.orthogonal_(linear.weight, gain=output_gain if last else INIT_GAINS[activation])
            nn.init.zeros_(linear.bias)
            layers.append(linear)
            if not last:
                layers.append(ACTIVATIONS[activation]())
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)

    def num_parameters(self) -> int:
        return count_parameters(self)


class CNNTrunk(nn.Module):
    """1-D CNN over the observation as a 1-channel signal of length ``obs_dim``.

    Conv1d layers with ``channels`` outputs, kernel ``kernel_size``, "same" padding and the
    activation after each; the output is flattened to ``out_features = channels[-1] * obs_dim``.
    Parameters: sum over layers of c_out * (c_in * kernel_size + 1).
    """

    def __init__(self, obs_dim: int, channels: tuple[int, ...] = (8, 16), kernel_size: int = 3,
                 activation: str = "relu"):
        super().__init__()
        _check_positive_int("CNNTrunk obs_dim", obs_dim)
        if activation not in ACTIVATIONS:
            raise ValueError(f"CNNTrunk activation must be one of {tuple(ACTIVATIONS)}, got {activation!r}")
        self.obs_dim = obs_dim
        layers: list[nn.Module] = []
        c_in = 1
        for c_out in channels:
            conv = nn.Conv1d(c_in, c_out, kernel_size, padding=kernel_size // 2)
            nn.init.orthogonal_(conv.weight, gain=INIT_GAINS[activation])
            nn.init.zeros_(conv.bias)
            layers += [conv, ACTIVATIONS[activation]()]
            c_in = c_out
        self.convs = nn.Sequential(*layers)
        self.out_features = channels[-1] * obs_dim

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """``obs`` (N, obs_dim) -> (N, out_features)."""
        return self.convs(obs.unsqueeze(-2)).flatten(-2)

    def num_parameters(self) -> int:
        return count_parameters(self)


class KANHead(nn.Module):
    """Linear bottleneck -> tanh(LayerNorm) -> one KAN layer.

    The tanh(LayerNorm) keeps the KAN input inside its grid (-1, 1); LayerNorm normalises each
    sample over its own features only, so nothing depends on the batch. Parameters:
    (in + 1) * bottleneck + 2 * bottleneck + bottleneck * out * (G + k + 1).
    """

    def __init__(self, in_features: int, out_features: int, bottleneck: int = 16, grid_size: int = 5,
                 spline_order: int = 3, init_scale: float = 1.0, basis: str = "dense"):
        super().__init__()
        self.bottleneck = nn.Linear(in_features, bottleneck)
        nn.init.orthogonal_(self.bottleneck.weight)
        nn.init.zeros_(self.bottleneck.bias)
        self.norm = nn.LayerNorm(bottleneck)
        self.kan = KANLayer(bottleneck, out_features, grid_size, spline_order, init_scale=init_scale,
                            basis=basis)
        self.in_features = in_features
        self.out_features = out_features

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.kan(torch.tanh(self.norm(self.bottleneck(x))))

    def num_parameters(self) -> int:
        return count_parameters(self)


def kan_head_num_parameters(in_features: int, out_features: int, bottleneck: int = 16, grid_size: int = 5,
                            spline_order: int = 3) -> int:
    """Parameter count of :class:`KANHead` (bottleneck + LayerNorm + KAN layer)."""
    return (in_features + 1) * bottleneck + 2 * bottleneck + bottleneck * out_features * (
        grid_size + spline_order + 1
    )


def kan_matched_hidden(in_features: int, out_features: int, target_parameters: int) -> int:
    """Hidden width h of a one-hidden-layer MLP head in -> h -> out closest to ``target_parameters``.

    The head has h (in + 1 + out) + out parameters; h is that count solved for and rounded. The
    rounding error is at most (in + 1 + out) / 2 parameters, under 5% of a KAN head's count for
    any sizes (that count exceeds 16 (in + 9 out)).
    """
    per_unit = in_features + 1 + out_features
    return max(1, round((target_parameters - out_features) / per_unit))


class Actor(nn.Module):
    """Gaussian policy: ``trunk`` -> ``head`` gives the mean; state-independent std.

    ``std_logit`` is theta of std = std_scale * sigmoid(theta) (one value per action dimension).
    """

    def __init__(self, kind: str, obs_dim: int, act_dim: int, trunk: nn.Module, head: nn.Module,
                 config: ActorConfig):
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
        return self.distribution(obs).log_prob(actions).sum(-1)

    def evaluate_actions(self, obs: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(log_prob (B,), entropy (B,)) with one forward pass (the PPO update)."""
        _check_last_dim(f"{self.kind} actor", "actions", actions, self.act_dim)
        dist = self.distribution(obs)
        return dist.log_prob(actions).sum(-1), dist.entropy().sum(-1)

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
            raise ValueError(f"num_parameters part must be one of ('all', 'trunk', 'head', 'std'), got {part!r}")
        return count_parameters(parts[part])

    def parameter_counts(self) -> dict[str, int]:
        """{"trunk", "head", "std", "all"} -> parameter count."""
        return {p: self.num_parameters(p) for p in ("trunk", "head", "std", "all")}


def make_actor(kind: str, obs_dim: int, act_dim: int, config: ActorConfig | None = None) -> Actor:
    """Build an actor of ``kind`` in ``ACTOR_KINDS`` for observations of ``obs_dim`` numbers."""
    if kind not in ACTOR_KINDS:
        raise ValueError(f"actor kind must be one of {ACTOR_KINDS}, got {kind!r}")
    _check_positive_int("obs_dim", obs_dim)
    _check_positive_int("act_dim", act_dim)
    config = ActorConfig() if config is None else config
    gain = config.output_init_scale
    if kind == "mlp":
        trunk: nn.Module = nn.Identity()
        head: nn.Module = MLP(obs_dim, config.mlp_hidden, act_dim, config.activation, output_gain=gain)
        return Actor(kind, obs_dim, act_dim, trunk, head, config)
    trunk = CNNTrunk(obs_dim, config.cnn_channels, config.cnn_kernel_size, config.activation)
    features = trunk.out_features
    if kind == "cnn":
        head = MLP(features, config.cnn_head_hidden, act_dim, config.activation, output_gain=gain)
    elif kind == "ckan":
        head = KANHead(features, act_dim, config.kan_bottleneck, config.kan_grid_size,
                       config.kan_spline_order, init_scale=gain, basis=config.kan_basis)
    else:  # "cnn-kanmatched"
        target = kan_head_num_parameters(features, act_dim, config.kan_bottleneck, config.kan_grid_size,
                                         config.kan_spline_order)
        hidden = kan_matched_hidden(features, act_dim, target)
        head = MLP(features, (hidden,), act_dim, config.activation, output_gain=gain)
    return Actor(kind, obs_dim, act_dim, trunk, head, config)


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
                first.kind, first.obs_dim, first.act_dim, first.config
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
            raise ValueError(f"BatchedActors actions: expected shape {tuple(mean.shape)}, got {tuple(actions.shape)}")
        std = self.std().unsqueeze(1).expand_as(mean)
        return torch.distributions.Normal(mean, std).log_prob(actions).sum(-1)

    @torch.no_grad()
    def sample(self, obs: torch.Tensor, generator: torch.Generator | None = None,
               deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """(actions (A, B, act_dim), log_probs (A, B)); ``deterministic`` returns the means."""
        mean = self.forward(obs)
        std = self.std().unsqueeze(1).expand_as(mean)
        if deterministic:
            actions = mean
        else:
            noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
            actions = mean + std * noise
        log_probs = torch.distributions.Normal(mean, std).log_prob(actions).sum(-1)
        return actions, log_probs
