"""``train(algo, cfg, episodes, seed, ...)``: HAPPO on the crowdsensing network, one call.

Algorithms (the actor kind of :func:`mcs.agents.networks.make_actor <mcs.agents.networks.actor.make_actor>`):
``"ckan-happo"`` (CNN trunk + KAN head, the paper's method), ``"cnn-happo"`` (CNN trunk + MLP
head), ``"mlp-happo"`` (MLP, the original HAPPO) and ``"cnnmatched-happo"`` (CNN trunk + an MLP
head with as many parameters as the KAN head: the control that separates "KAN" from "more
parameters").

Episodes: every iteration rolls out ``num_envs`` environments for one episode (``N`` slots), so a
run of ``episodes`` episodes makes ``ceil(episodes / num_envs)`` iterations; the curves hold the
first ``episodes`` episodes. Training environments use seed ``seed`` (evaluation seeds start at
:data:`mcs.envs.evaluate.EVAL_SEED`, held out). The same arguments give the same curves: all randomness
comes from ``seed`` and ``torch.set_num_threads(num_threads)`` fixes the order of reductions
(restored afterwards).

:class:`TrainingRun` is the same computation in steps, with exact checkpoints; :mod:`mcs.agents.resume`
saves and resumes them, for the CLI and the experiment runner alike.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np
import torch
from tqdm.auto import tqdm

from mcs.agents.happo import HAPPOConfig, HAPPOTrainer, per_type_key
from mcs.agents.policy import HAPPOPolicy, user_input_features
from mcs.core.validation import check_int
from mcs.envs.multiagent import UAVMCSVecEnv
from mcs.model.config import ScenarioConfig

#: The algorithms of :func:`train` (``python -m mcs train --algo``) -> the actor kind each trains
#: (:func:`~mcs.agents.networks.actor.make_actor`).
ALGORITHMS = {
    "ckan-happo": "ckan",
    "cnn-happo": "cnn",
    "mlp-happo": "mlp",
    "cnnmatched-happo": "cnn-kanmatched",
}
#: The training budget of the book's figures (episodes per run); `python -m benchmarks.bench train --report`
#: measures its cost and whether the runs converge.
PAPER_EPISODES = 8000
#: The tag of the checkpoints :meth:`TrainingRun.state_dict` writes (named tensors, no pickled objects);
#: earlier versions of mcs wrote the tags of EARLIER_FORMATS, which :mod:`mcs.agents.resume` sets aside.
CHECKPOINT_FORMAT = "mcs-happo-checkpoint-v2"
EARLIER_FORMATS = ("mcs-happo-checkpoint-v1",)


class RunMismatch(ValueError):
    """A sound checkpoint of another run: a setting differs, or it trained more episodes than asked for."""


@dataclass
class TrainResult:
    """What :func:`train` returns.

    ``curves``: name -> per-episode array: ``user_reward`` / ``uav_reward`` (the episode return of
    one agent, averaged over the agents of that type), ``processed_mbit`` and ``objective_mbit``
    (per episode; book: Modelling decisions, 'The processed-data metric') and ``violation_rate``
    (fraction of agent-slots breaking a hard
    constraint). ``policy``: the trained :class:`~mcs.agents.policy.HAPPOPolicy`. ``config``: the
    :class:`~mcs.agents.happo.config.HAPPOConfig` used; ``scenario``: the
    :class:`~mcs.model.config.ScenarioConfig`.
    """

    algo: str
    curves: dict[str, np.ndarray]
    policy: HAPPOPolicy
    config: HAPPOConfig
    scenario: ScenarioConfig
    seed: int
    episodes: int
    iterations: int
    wall_s: float
    timings: dict[str, float]  # mean seconds per iteration of "rollout_s" and "update_s"


def make_config(
    algo: str, num_envs: int | None = None, base: HAPPOConfig | None = None, **overrides
) -> HAPPOConfig:
    """The :class:`~mcs.agents.happo.config.HAPPOConfig` of ``algo``: ``base`` (default ``HAPPOConfig()``)
    with its actor kind, ``num_envs`` and ``overrides`` (HAPPOConfig fields, and single per-type settings as
    :meth:`HAPPOConfig.replace <mcs.agents.happo.config.HAPPOConfig.replace>` reads them:
    ``**{"per_type.uav.actor_lr": 3e-4}`` or the older ``actor_lr_uavs=3e-4``). Unknown names raise
    ``ValueError``."""
    if algo not in ALGORITHMS:
        raise ValueError(f"algo must be one of {tuple(ALGORITHMS)}, got {algo!r}")
    base = HAPPOConfig() if base is None else base
    names = {f.name for f in dataclasses.fields(HAPPOConfig)}
    unknown = sorted(name for name in overrides if name not in names and per_type_key(name) is None)
    if unknown:
        raise ValueError(
            f"unknown training option(s) {unknown}; HAPPOConfig fields are {sorted(names)}, and "
            "per_type.<agent type>.<setting> one setting of an agent type"
        )
    changes = {"actor_kind": ALGORITHMS[algo], **overrides}
    if num_envs is not None:
        changes["num_envs"] = num_envs
    return base.replace(**changes)


class TrainingRun:
    """A training run advanced one iteration at a time (:meth:`~TrainingRun.step`), checkpointable exactly.

    Args as :func:`train`. ``total_iterations`` iterations make the run; :meth:`result` gives the
    :class:`TrainResult` at any point.
    """

    def __init__(
        self,
        algo: str,
        cfg: ScenarioConfig | None = None,
        episodes: int = PAPER_EPISODES,
        seed: int = 0,
        num_envs: int | None = None,
        config: HAPPOConfig | None = None,
        **overrides,
    ):
        check_int("episodes", episodes, 1)
        check_int("seed", seed, 0)
        if cfg is not None and not isinstance(cfg, ScenarioConfig):
            raise ValueError(f"cfg must be a ScenarioConfig or None, got {type(cfg).__name__}")
        self.algo = algo
        self.scenario = ScenarioConfig() if cfg is None else cfg
        self.config = make_config(algo, num_envs, base=config, **overrides)
        self.seed = seed
        self.episodes = episodes
        self.trainer = self._new_trainer()
        episodes_per_iteration = self.config.num_envs * self.trainer.rollout_length // self.scenario.num_slots
        self.total_iterations = math.ceil(episodes / max(episodes_per_iteration, 1))
        self.wall_s = 0.0

    def _new_trainer(self) -> HAPPOTrainer:
        features = user_input_features(self.scenario, self.config.actor_relative_features)
        env = UAVMCSVecEnv(self.scenario, num_envs=self.config.num_envs, seed=self.seed)
        return HAPPOTrainer(env, self.config, seed=self.seed, features=features, meta=self.describe())

    @property
    def iteration(self) -> int:
        return self.trainer.iteration

    @property
    def finished(self) -> bool:
        return self.trainer.iteration >= self.total_iterations

    def step(self) -> None:
        """One training iteration (rollout + update)."""
        start = time.perf_counter()
        self.trainer.train_iteration()
        self.wall_s += time.perf_counter() - start

    def curves(self) -> dict[str, np.ndarray]:
        return {
            name: np.asarray(values[: self.episodes], dtype=np.float64)
            for name, values in self.trainer.curves.items()
        }

    def result(self) -> TrainResult:
        timings = self.trainer.timings
        mean = {
            key: float(np.mean([t[key] for t in timings])) if timings else 0.0
            for key in ("rollout_s", "update_s")
        }
        return TrainResult(
            self.algo,
            self.curves(),
            self.trainer.snapshot(),
            self.config,
            self.scenario,
            self.seed,
            min(self.episodes, self.trainer.episodes_done),
            self.trainer.iteration,
            self.wall_s,
            mean,
        )

    def describe(self) -> dict:
        """JSON-ready identity of the run (what must match to resume it)."""
        return {
            "algo": self.algo,
            "seed": self.seed,
            "config": self.config.to_dict(),
            "scenario": self.scenario.to_dict(),
        }

    def state_dict(self) -> dict:
        """The format tag, :meth:`describe`, the seconds trained and the trainer's exact state
        (:meth:`mcs.agents.happo.HAPPOTrainer.state_dict <mcs.agents.happo.trainer.HAPPOTrainer.state_dict>`):
        named tensors and plain values, no pickled objects."""
        return {
            "format": CHECKPOINT_FORMAT,
            "run": self.describe(),
            "wall_s": self.wall_s,
            "trainer": self.trainer.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        """Go on from ``state`` (of :meth:`state_dict`). ``ValueError`` for another format,
        :class:`RunMismatch` for a checkpoint of another run (a setting differs, or more episodes
        trained than this run asks for); a state that fails to load leaves the run as it was before."""
        if state.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"not a training checkpoint (format {CHECKPOINT_FORMAT})")
        if state["run"] != self.describe():
            raise RunMismatch(
                "the checkpoint belongs to a different run: "
                + "; ".join(run_differences(state["run"], self.describe()))
            )
        trainer = self._new_trainer()  # a state that fails half-way must not leave a half-loaded run
        trainer.load_state_dict(state["trainer"])
        if trainer.episodes_done > self.episodes:
            done = trainer.episodes_done
            raise RunMismatch(
                f"the checkpoint has trained {done} episodes, more than the {self.episodes} "
                f"asked for: ask for at least {done} to go on, or train into another folder"
            )
        self.trainer, self.wall_s = trainer, float(state["wall_s"])


def run_differences(saved: dict, wanted: dict, prefix: str = "") -> list[str]:
    """``"field: saved -> wanted"`` for every field in which two run descriptions differ (nested dicts
    by dotted names)."""
    out = []
    for key in sorted(set(saved) | set(wanted)):
        a, b = saved.get(key), wanted.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out += run_differences(a, b, f"{prefix}{key}.")
        elif a != b:
            out.append(f"{prefix}{key}: {a!r} in the checkpoint, {b!r} now")
    return out


def train(
    algo: str,
    cfg: ScenarioConfig | None = None,
    episodes: int = PAPER_EPISODES,
    seed: int = 0,
    num_envs: int | None = None,
    progress: bool = False,
    num_threads: int | None = 1,
    config: HAPPOConfig | None = None,
    **overrides,
) -> TrainResult:
    """Train ``algo`` on scenario ``cfg`` for ``episodes`` episodes and return a :class:`TrainResult`.

    Args:
        algo: one of :data:`~mcs.agents.train.ALGORITHMS`.
        cfg: the scenario (``ScenarioConfig()``, the paper's, by default).
        episodes: training episodes (default :data:`~mcs.agents.train.PAPER_EPISODES`, the figures' budget).
        seed: seeds everything (networks, action noise, permutations, environments).
        num_envs: parallel environments (default ``HAPPOConfig.num_envs``).
        progress: show a tqdm bar.
        num_threads: torch threads during training (restored afterwards); ``None`` leaves them.
        config: base :class:`~mcs.agents.happo.config.HAPPOConfig` (default ``HAPPOConfig()``); e.g.
            ``HAPPOConfig.harl()``.
        **overrides: :class:`~mcs.agents.happo.config.HAPPOConfig` fields, e.g. ``critic="shared"``, and
            per-type settings (:func:`make_config`), e.g. ``**{"per_type.uav.actor_lr": 3e-4}``.
    """
    previous_threads = torch.get_num_threads()
    if num_threads is not None:
        torch.set_num_threads(num_threads)
    try:
        run = TrainingRun(algo, cfg, episodes, seed, num_envs, config=config, **overrides)

        with tqdm(total=run.total_iterations, disable=not progress, desc=algo, unit="it") as bar:
            while not run.finished:
                run.step()
                bar.update()
                if progress:
                    bar.set_postfix(mbit=f"{run.trainer.curves['processed_mbit'][-1]:.0f}")
        return run.result()
    finally:
        torch.set_num_threads(previous_threads)
