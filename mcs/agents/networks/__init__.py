"""The actors of CKAN-, CNN- and MLP-HAPPO (book: Modelling decisions, 'The networks').

Actors (built by :func:`~mcs.agents.networks.actor.make_actor`) map an observation ``(B, obs_dim)`` to the
mean ``(B, act_dim)`` of a diagonal Gaussian policy in the raw action units; the environment clips actions to
[-1, 1]. The mean is left unsquashed by default, as in the HAPPO authors' code (``ActorConfig.tanh_mean``
squashes it instead); the last layer starts near zero, so the first policy's mean is about 0.
The standard deviation is one learned vector per actor, independent of the state:
``std = 0.5 * sigmoid(theta)`` with ``theta`` starting at 1, i.e. std ~ 0.3655.

Kinds:

* ``"mlp"``: MLP obs -> 64 -> 64 -> act (no trunk).
* ``"cnn"``: :class:`~mcs.agents.networks.layers.CNNTrunk` (1-D CNN over the observation as a 1-channel
  signal) + MLP head features -> 64 -> 64 -> act.
* ``"ckan"``: the same trunk + :class:`~mcs.agents.networks.layers.KANHead`: linear bottleneck to 16 features,
  tanh(LayerNorm), one :class:`~mcs.agents.kan.KANLayer` 16 -> act. The bottleneck and LayerNorm count as head
  parameters.
* ``"cnn-kanmatched"``: the same trunk + MLP head features -> h -> act, with ``h`` chosen so the
  head's parameter count matches the KAN head's (within 5% for every obs/act size; see
  :func:`~mcs.agents.networks.config.kan_matched_hidden`).

:class:`~mcs.agents.networks.batched.BatchedActors` evaluates many actors of one architecture in one
vectorised call (rollouts). The KAN layer and its bases live in :mod:`mcs.agents.kan` and are re-exported
here, beside the networks built from them.

Modules: :mod:`~mcs.agents.networks.config` (:class:`~mcs.agents.networks.config.ActorConfig`, parameter
counts), :mod:`~mcs.agents.networks.layers` (the trunk and the heads), :mod:`~mcs.agents.networks.actor`
(:class:`~mcs.agents.networks.actor.Actor`, :func:`~mcs.agents.networks.actor.make_actor`),
:mod:`~mcs.agents.networks.batched` (:class:`~mcs.agents.networks.batched.BatchedActors`).
"""

from mcs.agents.kan import KANLayer, bspline_basis, bspline_basis_closed_form
from mcs.agents.networks.actor import Actor, gaussian_log_prob, make_actor
from mcs.agents.networks.batched import BatchedActors
from mcs.agents.networks.config import (
    ACTIVATIONS,
    ACTOR_KIND,
    ACTOR_KINDS,
    INIT_GAINS,
    ActorConfig,
    count_parameters,
    kan_head_num_parameters,
    kan_matched_hidden,
    register_actor_kind,
)
from mcs.agents.networks.layers import MLP, CNNTrunk, KANHead

__all__ = [
    "ACTIVATIONS",
    "ACTOR_KIND",
    "ACTOR_KINDS",
    "INIT_GAINS",
    "ActorConfig",
    "Actor",
    "BatchedActors",
    "CNNTrunk",
    "KANHead",
    "KANLayer",
    "MLP",
    "bspline_basis",
    "bspline_basis_closed_form",
    "gaussian_log_prob",
    "count_parameters",
    "kan_head_num_parameters",
    "kan_matched_hidden",
    "make_actor",
    "register_actor_kind",
]
