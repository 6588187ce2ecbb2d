"""HAPPO: heterogeneous-agent PPO with the sequential update (Kuba et al. 2022;
book: Modelling decisions, 'The order of the agent updates').

Modules: :mod:`~mcs.agents.happo.config` (:class:`~mcs.agents.happo.config.HAPPOConfig`, its presets and
per-type settings), :mod:`~mcs.agents.happo.critics` (:class:`~mcs.agents.happo.critics.StackedCritics`,
:class:`~mcs.agents.happo.critics.ValueNorm`), :mod:`~mcs.agents.happo.trainer`
(:class:`~mcs.agents.happo.trainer.HAPPOTrainer`) and :mod:`~mcs.agents.happo.checkpoint` (the trainer's
checkpoint format).

The pieces, HARL-style: the runner (:meth:`HAPPOTrainer.collect
<mcs.agents.happo.trainer.HAPPOTrainer.collect>`, rollouts of a :class:`~mcs.envs.multiagent.MultiAgentVecEnv`
into a :class:`~mcs.agents.buffer.RolloutBuffer`), the actors (:class:`~mcs.agents.policy.GroupActors` inside
a :class:`~mcs.agents.policy.HAPPOPolicy`), the critics (:class:`~mcs.agents.happo.critics.StackedCritics`,
with :class:`~mcs.agents.happo.critics.ValueNorm`) and the update (:meth:`HAPPOTrainer.update
<mcs.agents.happo.trainer.HAPPOTrainer.update>`). Every hyperparameter is a field of
:class:`~mcs.agents.happo.config.HAPPOConfig`.

One iteration
    1. Roll out ``E`` environments for ``T`` steps with the current stochastic policy.
    2. Values ``V_i(s_t)`` of all critics in one call; GAE per value head
       (:func:`mcs.agents.buffer.compute_gae`, ``delta_t = r_t + gamma V(s_{t+1}) - V(s_t)``: the paper prints
       ``+ V(s_t)``, an erratum).
    3. Draw a random permutation of the *agent blocks* from the trainer's seeded generator; ``M = 1``
       (``sequential_correction=False`` keeps ``M = 1`` for every block: the blocks' updates no longer
       depend on one another, as in MAPPO's simultaneous update).
       For each block in that order: ``ppo_epochs`` epochs of the clipped surrogate
       ``min(rho A_hat, clip(rho, 1 - eps, 1 + eps) A_hat) * M`` (``rho`` the agent's ratio, ``A_hat`` its
       normalised advantage), minus ``entropy_coef`` times the entropy, gradient-norm clipping and the
       block's own Adam; then ``M <- M * prod_{agents of the block} pi_new(a|o) / pi_old(a|o)`` on the
       stored actions, without gradient (HAPPO's sequential update; the paper's Algorithm 1 nests
       the epochs outside the agents, the theory and the authors' code put the agents outside).
    4. Critics: ``critic_epochs`` epochs of ``0.5 (V(s) - R)^2`` on value-normalised targets.

Agent blocks
    A group whose agents have separate networks contributes one block per agent. A group in
    ``share_actor_types`` has one network (with ``agent_one_hot``, the agent's one-hot index
    appended to its input) and is a single block: its agents are updated together, each sample's
    surrogate uses that agent's own ratio and advantage, and the block's ratio in ``M`` is the
    product of its agents' ratios (the joint policy of the block is the product of its agents'
    policies).

Critics (``critic``)
    ``"per_agent"`` (the paper): one value network per agent, ``V_i(s)`` on the global state, trained
    on that agent's reward with its agent type's discount. All of them run in one call with stacked
    weights; each is clipped and normalised on its own, exactly as separate networks would be.
    ``"shared"`` (the HAPPO authors' code): one ``V(s)`` on the team reward (the mean reward of all
    agents), discount ``gamma``; every agent gets the same advantage. Where the environment says which
    entries of the state copy one quantity (``state_sources``; the crowdsensing network's 781 entries
    hold 121), the critics take each quantity once and compute the same values and gradients at a
    fraction of the work (:class:`~mcs.agents.happo.critics.StackedCritics`).

The episode end
    The crowdsensing episode has a fixed horizon of N slots and the slot index is part of the state
    (``cfg.state_time_feature``), so its last step is a true end of the task: by default a
    truncation is treated as terminal (no bootstrap; ``bootstrap_truncation=True`` adds
    ``gamma V(s_N)`` for tasks whose time limit is not part of the state).
"""

from mcs.agents.happo.config import (
    ACTOR_SIZES,
    CRITIC_MODES,
    DEFAULT_PER_TYPE,
    OLDER_SPELLINGS,
    SETTINGS,
    TUNED_ACTOR,
    HAPPOConfig,
    TypeSettings,
    ignored_settings,
    per_type_key,
)
from mcs.agents.happo.critics import StackedCritics, ValueNorm
from mcs.agents.happo.trainer import AgentBlock, HAPPOTrainer

__all__ = [
    "ACTOR_SIZES",
    "CRITIC_MODES",
    "DEFAULT_PER_TYPE",
    "OLDER_SPELLINGS",
    "SETTINGS",
    "TUNED_ACTOR",
    "AgentBlock",
    "HAPPOConfig",
    "HAPPOTrainer",
    "StackedCritics",
    "TypeSettings",
    "ValueNorm",
    "ignored_settings",
    "per_type_key",
]
