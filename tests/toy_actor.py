"""A reader's own actor kind, in a module of its own: one linear layer from the observation to the
mean. Importing this module registers it as ``"toy-linear"``
(:func:`mcs.agents.networks.register_actor_kind`)."""

from torch import nn

from mcs.agents.networks import register_actor_kind


@register_actor_kind("toy-linear")
def linear(obs_dim: int, act_dim: int, config) -> tuple[nn.Module, nn.Module]:
    return nn.Identity(), nn.Linear(obs_dim, act_dim)
