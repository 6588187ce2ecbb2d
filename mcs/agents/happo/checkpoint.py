"""The HAPPO trainer's checkpoint format: everything needed to continue training exactly.

:func:`trainer_state` gathers the networks, optimisers, normalisers, random generators, the
environments' state and the episode bookkeeping into a dict that ``torch.save`` writes and
``torch.load(weights_only=True)`` reads back; :func:`load_trainer_state` is its inverse.
"""

from __future__ import annotations

import numpy as np
import torch


def trainer_state(trainer) -> dict:
    """The state of the :class:`~mcs.agents.happo.HAPPOTrainer` ``trainer`` (torch-saveable, ``weights_only`` safe)."""
    return {
        "iteration": trainer.iteration,
        "actors": {name: a.state_dict() for name, a in trainer.policy.actors.items()},
        "actor_optimizers": [b.optimizer.state_dict() for b in trainer.blocks],
        "critic": trainer.critic.state_dict(),
        "critic_optimizer": trainer.critic_optimizer.state_dict(),
        "value_norm": trainer.value_norm.state_dict() if trainer.value_norm is not None else None,
        "obs_norm": {name: n.state_dict() for name, n in trainer.policy.obs_norm.items()},
        "state_norm": trainer.state_norm.state_dict() if trainer.state_norm is not None else None,
        "numpy_rng": trainer.rng.bit_generator.state,
        "torch_generator": trainer.generator.get_state(),
        "policy_generator": trainer.policy.generator.get_state(),
        "env": torch.frombuffer(bytearray(trainer.env.get_state()), dtype=torch.uint8),
        "obs": {name: torch.from_numpy(np.array(o)) for name, o in trainer._obs.items()},
        "state": torch.from_numpy(np.array(trainer._state)),
        "episode_return": {name: torch.from_numpy(r.copy()) for name, r in trainer._episode_return.items()},
        "episode_metric": {name: torch.from_numpy(m.copy()) for name, m in trainer._episode_metric.items()},
        "episode_steps": torch.from_numpy(trainer._episode_steps.copy()),
        "curves": {name: list(values) for name, values in trainer.curves.items()},
    }


def load_trainer_state(trainer, state: dict) -> None:
    """Inverse of :func:`trainer_state`, on a trainer built with the same env kind, config and seed."""
    trainer.iteration = int(state["iteration"])
    for name, actor_state in state["actors"].items():
        trainer.policy.actors[name].load_state_dict(actor_state)
        trainer.policy.actors[name].refresh()
    for block, opt_state in zip(trainer.blocks, state["actor_optimizers"], strict=True):
        block.optimizer.load_state_dict(opt_state)
    trainer.critic.load_state_dict(state["critic"])
    trainer.critic_optimizer.load_state_dict(state["critic_optimizer"])
    if trainer.value_norm is not None:
        trainer.value_norm.load_state_dict(state["value_norm"])
    for name, norm_state in state["obs_norm"].items():
        trainer.policy.obs_norm[name].load_state_dict(norm_state)
    if trainer.state_norm is not None:
        trainer.state_norm.load_state_dict(state["state_norm"])
    trainer.rng.bit_generator.state = state["numpy_rng"]
    trainer.generator.set_state(state["torch_generator"])
    trainer.policy.generator.set_state(state["policy_generator"])
    trainer.env.set_state(state["env"].numpy().tobytes())
    trainer._obs = {name: o.numpy().copy() for name, o in state["obs"].items()}
    trainer._state = state["state"].numpy().copy()
    trainer._episode_return = {name: r.numpy().copy() for name, r in state["episode_return"].items()}
    trainer._episode_metric = {name: m.numpy().copy() for name, m in state["episode_metric"].items()}
    trainer._episode_steps = state["episode_steps"].numpy().copy()
    trainer.curves = {name: list(values) for name, values in state["curves"].items()}
