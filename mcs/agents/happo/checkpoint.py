"""The HAPPO trainer's checkpoint format: everything needed to continue training exactly.

:meth:`HAPPOTrainer.state_dict <mcs.agents.happo.trainer.HAPPOTrainer.state_dict>` gathers the networks,
optimisers, normalisers, random generators, the environments' state and the episode bookkeeping into a dict of
named tensors, ints, floats, strings and lists (no pickled objects), which ``torch.save`` writes and
``torch.load(weights_only=True)`` reads back; :meth:`~mcs.agents.happo.trainer.HAPPOTrainer.load_state_dict`
is its inverse. :func:`to_tensors` and :func:`to_arrays` convert the numpy arrays of an environment's
state to tensors and back.
"""

from __future__ import annotations

import numpy as np
import torch


def to_tensors(tree):
    """``tree`` (nested dicts) with every numpy array replaced by a tensor copy of it; other leaves as
    they are."""
    if isinstance(tree, dict):
        return {key: to_tensors(value) for key, value in tree.items()}
    if isinstance(tree, np.ndarray):
        return torch.from_numpy(tree.copy())
    return tree


def to_arrays(tree):
    """Inverse of :func:`to_tensors`: every tensor becomes a numpy array (a copy)."""
    if isinstance(tree, dict):
        return {key: to_arrays(value) for key, value in tree.items()}
    if isinstance(tree, torch.Tensor):
        return tree.numpy().copy()
    return tree
