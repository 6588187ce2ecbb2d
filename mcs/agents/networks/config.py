"""The actors' settings (:class:`~mcs.agents.networks.config.ActorConfig`) and the parameter counts that size
the heads.

:func:`kan_matched_hidden` picks the width of the ``"cnn-kanmatched"`` head so that its parameter
count matches the KAN head's (:func:`kan_head_num_parameters`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

from torch import nn

from mcs.agents.kan import KAN_BASIS_MODES
from mcs.core.validation import (
    NON_EMPTY_SIZES,
    NON_NEGATIVE_INT,
    SIZES,
    Rule,
    check_known_fields,
    checked,
    choice,
    finite,
    flag,
    is_int,
    lists_to_tuples,
    positive,
    positive_int,
    validate,
)

#: The registry of actor kinds, name -> the function that builds its trunk and head,
#: ``build(obs_dim, act_dim, config) -> (trunk, head)``. mcs.agents.networks.actor registers the book's four
#: (mlp, cnn, ckan, cnn-kanmatched) in that order; :func:`register_actor_kind` adds one of a reader's own.
ACTOR_KINDS: dict[str, Callable[[int, int, ActorConfig], tuple[nn.Module, nn.Module]]] = {}
ACTOR_KIND = Rule(
    "a registered actor kind (mcs.agents.networks.ACTOR_KINDS)",
    lambda v: isinstance(v, str) and v in ACTOR_KINDS,
)


def register_actor_kind(name: str):
    """A decorator that registers ``build(obs_dim, act_dim, config) -> (trunk, head)`` as the actor kind
    ``name``, so that :func:`mcs.agents.networks.make_actor <mcs.agents.networks.actor.make_actor>`,
    ``HAPPOConfig(actor_kind=name)`` and a saved policy's loading all know it; a name registered already
    raises ``ValueError``."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"an actor kind's name must be a non-empty str, got {name!r}")
    if name in ACTOR_KINDS:
        raise ValueError(f"actor kind {name!r} is registered already")

    def register(build):
        ACTOR_KINDS[name] = build
        return build

    return register


ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "silu": nn.SiLU}
INIT_GAINS = {"relu": math.sqrt(2.0), "tanh": 5.0 / 3.0, "silu": 1.0}
ODD_SIZE = Rule("a positive odd int", lambda k: is_int(k) and k >= 1 and k % 2 == 1)
SIZE_FIELDS = ("mlp_hidden", "cnn_channels", "cnn_head_hidden")  # tuples that JSON gives back as lists


@dataclass(frozen=True)
class ActorConfig:
    """Sizes and initialisation of the actors. Every field is validated."""

    mlp_hidden: tuple[int, ...] = checked(SIZES, (64, 64))  # "mlp" actor: obs -> 64 -> 64 -> act
    cnn_channels: tuple[int, ...] = checked(
        NON_EMPTY_SIZES, (8, 16)
    )  # Conv1d output channels, one entry per layer
    cnn_kernel_size: int = checked(ODD_SIZE, 3)  # odd; "same" padding keeps the length = obs_dim
    cnn_head_hidden: tuple[int, ...] = checked(SIZES, (64, 64))  # "cnn" actor's MLP head after the trunk
    kan_bottleneck: int = positive_int(16)  # "ckan": linear features -> 16 before tanh(LayerNorm) and the KAN
    kan_grid_size: int = positive_int(5)  # G intervals over [-1, 1]
    kan_spline_order: int = checked(NON_NEGATIVE_INT, 3)  # cubic; G + 3 bases per input
    kan_basis: str = choice(
        "dense", KAN_BASIS_MODES
    )  # KANLayer fast path: "dense" (closed-form bases + matmul) or "gather"
    activation: str = choice("relu", tuple(ACTIVATIONS))  # hidden activation of the CNN trunk and the MLPs
    output_init_scale: float = positive(0.01)  # gain of the last layer (near zero: first policy ~ its mean)
    std_scale: float = positive(0.5)  # std = std_scale * sigmoid(theta)
    std_init_logit: float = finite(1.0)  # theta at init: std = 0.5 sigmoid(1) = 0.3655
    tanh_mean: bool = flag(False)  # squash the mean with tanh (default: raw mean, the env clips)

    def __post_init__(self):
        lists_to_tuples(self, SIZE_FIELDS)
        validate(self)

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


def kan_head_num_parameters(
    in_features: int, out_features: int, bottleneck: int = 16, grid_size: int = 5, spline_order: int = 3
) -> int:
    """Parameter count of :class:`~mcs.agents.networks.layers.KANHead` (bottleneck + LayerNorm + KAN
    layer)."""
    return (
        (in_features + 1) * bottleneck
        + 2 * bottleneck
        + bottleneck * out_features * (grid_size + spline_order + 1)
    )


def kan_matched_hidden(in_features: int, out_features: int, target_parameters: int) -> int:
    """Hidden width h of a one-hidden-layer MLP head in -> h -> out closest to ``target_parameters``.

    The head has h (in + 1 + out) + out parameters; h is that count solved for and rounded. The
    rounding error is at most (in + 1 + out) / 2 parameters, under 5% of a KAN head's count for
    any sizes (that count exceeds 16 (in + 9 out)).
    """
    per_unit = in_features + 1 + out_features
    return max(1, round((target_parameters - out_features) / per_unit))
