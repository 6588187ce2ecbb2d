"""Stable-Baselines3 PPO on the centralised view of the network: the single-agent baseline.

:func:`train_sb3_ppo` trains ``stable_baselines3.PPO("MlpPolicy")`` on the centralised problem of
:class:`mcs.envs.centralized_env.CentralizedEnv` (joint observation = ``VectorUAVMCS.state()``, joint
action = every agent's action, users first, team reward = mean agent reward) and returns an
:class:`SB3Policy`, which follows the policy protocol of :mod:`mcs.envs.evaluate` so that
:func:`mcs.envs.evaluate.evaluate` treats it like any trained policy.

The parallel copies are one :class:`CentralizedVecEnv`: an SB3 ``VecEnv`` over a single
``VectorUAVMCS(num_envs=E)``, so one numpy call steps all E copies. Each copy is the same MDP as a
``CentralizedEnv`` (a test checks equality step by step); SB3's usual ``DummyVecEnv`` of E
``CentralizedEnv`` objects steps them one by one in Python and is several times slower
(``python -m benchmarks.bench sb3`` measures both side by side). ``VecNormalize`` scales the reward only,
by default.

``SB3Policy.act`` rebuilds the joint observation from the grouped observations exactly as
``VectorUAVMCS.state()`` builds it: all user observations (users in index order), all UAV
observations, then ``slot / N`` when ``cfg.state_time_feature``. The slot index is not in the
grouped observations, so the policy counts its ``act`` calls: ``reset(num_envs)`` (which
``evaluate`` calls before every batch) sets the counter to 0, and it wraps to 0 after ``N`` calls,
so consecutive full episodes also line up without a reset.

Seeds: the training copies share one generator, ``PCG64(seed)``, with ``seed`` a training seed; the
validation and test episodes come from the other two ranges of :mod:`mcs.core.seeds`, so they are held out.
"""

from __future__ import annotations

import io
import math
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from mcs.core.atomic import write_atomic
from mcs.core.validation import FLAG, check, check_int
from mcs.envs.centralized_env import CentralizedEnv, split_joint_actions, team_rewards
from mcs.envs.vector_env import VectorUAVMCS
from mcs.model.config import ScenarioConfig, resolve_cfg
from mcs.model.layout import ObsLayout

# The starting exploration std of the HAPPO actors, 0.5 sigmoid(1) ~ 0.37
# (book: Modelling decisions, 'The networks'); SB3's default
# log_std_init = 0 (std 1.0) makes the exploring policy far worse than its own mean action.
DEFAULT_LOG_STD_INIT = math.log(0.5 / (1.0 + math.exp(-1.0)))
ROLLOUT_EPISODES_PER_ENV = 8  # n_steps = 8 episodes per environment per PPO update by default


def joint_observation(user_obs, uav_obs, slot: int, cfg: ScenarioConfig) -> np.ndarray:
    """``VectorUAVMCS.state()`` from grouped observations: (E, state_dim) float32.

    Args:
        user_obs: (E, K, du) user observations.
        uav_obs: (E, U, dv) UAV observations.
        slot: the slot index n the observations belong to (0 right after reset).
        cfg: the scenario (``state_time_feature`` decides whether ``slot / N`` is appended).
    """
    return ObsLayout.from_config(cfg).state(user_obs, uav_obs, slot / cfg.num_slots)


class CentralizedVecEnv(VecEnv):
    """E copies of :class:`~mcs.envs.centralized_env.CentralizedEnv` as one SB3 ``VecEnv``, stepped by one
    ``VectorUAVMCS``.

    Observation and action spaces are those of ``CentralizedEnv(cfg)``; ``step`` returns the E team
    rewards ``(sum_k r_k + sum_u r_u) / (K + U)``. All copies run in lockstep, so they all end
    together after ``cfg.num_slots`` steps, by truncation: each info then carries
    ``"terminal_observation"``, ``"TimeLimit.truncated": True`` (SB3 bootstraps the value there) and
    ``"episode": {"r", "l", "t"}`` (what SB3's ``Monitor`` reports), and the returned observations
    are those of the next episode, as with every SB3 ``VecEnv``. The other per-step infos of
    ``CentralizedEnv`` are not built (training does not read them).

    Seeding: ``VecEnv.seed(s)`` (called by ``PPO(seed=s)``) makes the next ``reset`` reseed the
    shared generator with ``PCG64(s)``; with ``num_envs=1`` the episodes are then bitwise those of
    ``CentralizedEnv.reset(seed=s)`` followed by unseeded resets.

    Attributes of the copies (``get_attr``, ``set_attr``, ``env_method``) are those of the one
    ``VectorUAVMCS``, shared by every index.
    """

    def __init__(self, cfg: ScenarioConfig | None = None, num_envs: int = 8, seed: int | None = 0):
        self.vector = VectorUAVMCS(resolve_cfg(cfg), num_envs=num_envs, seed=seed)
        self.cfg = self.vector.cfg
        self.render_mode = None
        spaces = CentralizedEnv(self.cfg)
        super().__init__(self.vector.num_envs, spaces.observation_space, spaces.action_space)
        self._actions: np.ndarray | None = None
        self._returns = np.zeros(self.vector.num_envs)
        self._start = time.perf_counter()

    def reset(self) -> np.ndarray:
        seed = self._seeds[0]  # SB3's seed(s) stores s, s + 1, ...; one generator needs only s
        self.vector.reset(seed=seed)
        self._reset_seeds()
        self._reset_options()
        self._returns[:] = 0.0
        return self.vector.state()

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions, dtype=np.float64)
        expected = (self.num_envs,) + self.action_space.shape
        if actions.shape != expected:
            raise ValueError(f"actions must have shape {expected}, got {actions.shape}")
        self._actions = actions

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("call step_async() before step_wait()")
        actions, self._actions = self._actions, None
        result = self.vector.step(*split_joint_actions(actions, self.vector.num_users, self.vector.num_uavs))
        rewards = team_rewards(result)
        self._returns += rewards
        observations = self.vector.state()
        dones = np.full(self.num_envs, bool(result.done))
        if result.done:
            elapsed = round(time.perf_counter() - self._start, 6)
            infos = [
                {
                    "terminal_observation": observations[i],
                    "TimeLimit.truncated": True,
                    "episode": {"r": float(self._returns[i]), "l": self.cfg.num_slots, "t": elapsed},
                }
                for i in range(self.num_envs)
            ]
            observations = self.reset()
        else:
            infos = [{} for _ in range(self.num_envs)]
        return observations, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        """Nothing to release: the copies live in this process."""

    def get_attr(self, attr_name: str, indices=None) -> list:
        value = getattr(self, attr_name) if attr_name == "render_mode" else getattr(self.vector, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        setattr(self.vector, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        result = getattr(self.vector, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


class SB3Policy:
    """A trained SB3 PPO model behind the policy protocol of :mod:`mcs.envs.evaluate` (see the module
    docstring).

    Attributes:
        model: the ``stable_baselines3.PPO`` model.
        cfg: the scenario it was trained on.
    """

    def __init__(self, model: PPO, cfg: ScenarioConfig | None = None):
        self.model = model
        self.cfg = resolve_cfg(cfg)
        K, U = self.cfg.num_users, self.cfg.num_uavs
        expected = K * (2 + U) + U * (3 + 2 * K)
        if model.action_space.shape != (expected,):
            raise ValueError(
                f"model's action space {model.action_space.shape} does not match cfg "
                f"(K={K}, U={U}: ({expected},))"
            )
        self._slot = 0

    def reset(self, num_envs: int | None = None) -> None:
        """Start of an episode: the slot counter (the state's time feature) goes back to 0."""
        self._slot = 0

    def act(self, user_obs, uav_obs, deterministic: bool = True):
        """(user_actions (E, K, 2 + U), uav_actions (E, U, 3 + 2K)) in raw units, clipped to [-1, 1]."""
        K, U = self.cfg.num_users, self.cfg.num_uavs
        user_obs = np.asarray(user_obs)
        uav_obs = np.asarray(uav_obs)
        if user_obs.ndim != 3 or user_obs.shape[1] != K or uav_obs.ndim != 3 or uav_obs.shape[1] != U:
            raise ValueError(
                f"observations must be (E, {K}, du) and (E, {U}, dv), got "
                f"{user_obs.shape} and {uav_obs.shape}"
            )
        state = joint_observation(user_obs, uav_obs, self._slot, self.cfg)
        actions, _ = self.model.predict(state, deterministic=deterministic)
        self._slot = (self._slot + 1) % self.cfg.num_slots
        actions = np.asarray(actions, dtype=np.float64).reshape(state.shape[0], -1)
        return split_joint_actions(actions, K, U)

    def save(self, path) -> None:
        """SB3's own zip file, written atomically; the scenario travels inside it (the model attribute
        ``mcs_scenario``). The optimizer's state is left out: the file is for acting, not for training on."""
        self.model.mcs_scenario = self.cfg.to_dict()
        buffer = io.BytesIO()
        optimizer = self.model.policy.optimizer
        moments, optimizer.state = optimizer.state, defaultdict(dict)  # Adam's moments: 2/3 of the file
        try:
            self.model.save(buffer)
        finally:
            optimizer.state = moments
        write_atomic(path, lambda handle: handle.write(buffer.getvalue()), binary=True)

    @classmethod
    def load(cls, path) -> "SB3Policy":
        """Inverse of :meth:`save` (``PPO.load`` on the CPU)."""
        model = PPO.load(Path(path), device="cpu")
        return cls(model, ScenarioConfig.from_dict(model.mcs_scenario))


def train_sb3_ppo(
    cfg: ScenarioConfig | None = None,
    total_env_steps: int = 160_000,
    seed: int = 0,
    num_envs: int = 8,
    normalize_reward: bool = True,
    **ppo_kwargs,
) -> SB3Policy:
    """Train SB3 PPO ("MlpPolicy") on :class:`~mcs.envs.centralized_env.CentralizedEnv` for
    ``total_env_steps`` slots.

    Args:
        cfg: the scenario (``None``: the paper's).
        total_env_steps: environment steps (slots, summed over the parallel environments); SB3
            rounds up to whole rollouts of ``n_steps * num_envs``. The default is the paper budget's
            8000 episodes of 20 slots.
        seed: seed of the model and of the environments' generator.
        num_envs: parallel copies of the centralised environment (one :class:`CentralizedVecEnv`).
        normalize_reward: wrap the environments in SB3's ``VecNormalize(norm_obs=False,
            norm_reward=True)`` (rewards divided by a running std of the discounted return; the
            usual SB3 practice, the counterpart of HAPPO's value normalisation). The team reward is
            dominated by UAV penalties of thousands of Mbit early on; in a measurement (40k steps,
            seed 0, 256 held-out episodes) PPO processed 763 Mbit per episode with it and 633 without.
            Observations are not normalised (they are already in [0, 1]), so acting needs no wrapper.
        **ppo_kwargs: passed to ``PPO``; they override the defaults: SB3's PPO defaults except
            ``n_steps = 8 N`` (8 episodes per environment per update, instead of 2048 slots),
            ``policy_kwargs = {"log_std_init": log(0.37)}`` (the HAPPO actors' starting std),
            ``device="cpu"``.

    Torch runs on one thread (``torch.set_num_threads(1)``), as every trainer of the project. These
    defaults were compared with ten one-change variants at HAPPO's tuning budget
    (``benchmarks/sb3_tuning.py``, ``book/results/sb3_tuning.txt``); none was better by more than the
    evaluation's noise.
    """
    cfg = resolve_cfg(cfg)
    total_env_steps = check_int("total_env_steps", total_env_steps, 1)
    seed = check_int("seed", seed, 0)
    num_envs = check_int("num_envs", num_envs, 1)
    torch.set_num_threads(1)
    check("normalize_reward", normalize_reward, FLAG)
    env = CentralizedVecEnv(cfg, num_envs=num_envs, seed=seed)
    model = build_ppo(env, cfg, seed, normalize_reward, **ppo_kwargs)
    model.learn(total_timesteps=total_env_steps)
    env.close()
    return SB3Policy(model, cfg)


def build_ppo(
    env: VecEnv, cfg: ScenarioConfig, seed: int, normalize_reward: bool = True, **ppo_kwargs
) -> PPO:
    """The untrained PPO model of :func:`train_sb3_ppo` on ``env`` (any ``VecEnv`` of the scenario).

    ``env`` is wrapped in ``VecNormalize(norm_obs=False, norm_reward=True)`` when
    ``normalize_reward``; ``ppo_kwargs`` override the defaults listed in :func:`train_sb3_ppo`.
    ``benchmarks.bench sb3`` builds the same model on a ``DummyVecEnv`` to time both environments.
    """
    if normalize_reward:
        env = VecNormalize(env, norm_obs=False, norm_reward=True, gamma=ppo_kwargs.get("gamma", 0.99))
    options = {
        "n_steps": ROLLOUT_EPISODES_PER_ENV * cfg.num_slots,
        "policy_kwargs": {"log_std_init": DEFAULT_LOG_STD_INIT},
        "device": "cpu",
        "seed": seed,
        "verbose": 0,
    }
    options.update(ppo_kwargs)
    return PPO("MlpPolicy", env, **options)
