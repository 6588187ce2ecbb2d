"""One measurement of ``python -m benchmarks.bench speed``, in a fresh process, on one source tree.

``python benchmarks/speed_worker.py TREE TASK ARGS_JSON`` prints one JSON line. The ``mcs`` and
``benchmarks`` packages of ``TREE`` are imported ahead of the installed ``mcs``, so one measurement
runs on the code of any commit that has the names it uses (``mcs.agents.train.train``,
``HAPPOTrainer``, ``HAPPOConfig.harl``, ``PettingZooVecEnv``, ``benchmarks.machine``). Tasks:

- ``train``: one HAPPO run on the crowdsensing network (``algo``, ``episodes``, ``seed``), one thread;
- ``mpe_time``: seconds per iteration of HAPPO on MPE ``simple_spread_v3`` at HARL's preset
  (:func:`mpe_trainer`), ``iterations`` timed after ``warmup``;
- ``mpe_learn``: the same trained to ``steps`` environment-steps, the team reward at each of ``marks``;
- ``machine``: :func:`benchmarks.machine.profile_update` of each of ``algos`` and the machine's peak.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

#: MPE simple_spread_v3 as HARL's preset runs it: 3 agents, 25 steps an episode, continuous actions.
MPE_AGENTS = 3
MPE_EPISODE_LENGTH = 25
MPE_NUM_ENVS = 20
MPE_HIDDEN = (128, 128)
#: Episodes averaged for the team reward at a mark: those of the last 10 iterations before it.
MARK_ITERATIONS = 10


def use_tree(tree: Path) -> None:
    """Import ``mcs`` and ``benchmarks`` from ``tree``: drop the editable install's finder, put ``tree``
    first on the path, and check where ``mcs`` came from."""
    sys.meta_path[:] = [
        finder
        for finder in sys.meta_path
        if not (getattr(finder, "__module__", "") or type(finder).__module__).startswith("__editable__")
    ]
    sys.path.insert(0, str(tree))
    import mcs

    found = Path(mcs.__file__).resolve()
    if not found.is_relative_to(tree.resolve()):
        raise RuntimeError(f"mcs was imported from {found}, not from the tree {tree}")


def _one_thread() -> None:
    import torch

    torch.set_num_threads(1)


def train_task(algo: str, episodes: int, seed: int) -> dict:
    from mcs.agents.train import train

    _one_thread()
    start = time.perf_counter()
    result = train(algo, episodes=episodes, seed=seed, num_threads=1)
    wall = time.perf_counter() - start
    mbit = result.curves["processed_mbit"]
    tail = mbit[-max(1, len(mbit) // 10) :]
    return {
        "wall_s": wall,
        "iterations": result.iterations,
        "s_per_iteration": wall / result.iterations,
        "rollout_s": result.timings["rollout_s"],
        "update_s": result.timings["update_s"],
        "last_tenth_processed_mbit": float(sum(tail) / len(tail)),
    }


def mpe_trainer(seed: int):
    """HAPPO at HARL's preset on ``simple_spread_v3`` (the ``mpe2`` package): 20 environments of 3 agents,
    continuous actions, MLP actors of 128 x 128, one shared critic, one thread."""
    from mpe2 import simple_spread_v3

    from mcs.agents.happo import HAPPOConfig, HAPPOTrainer
    from mcs.envs.multiagent import PettingZooVecEnv

    _one_thread()
    env = PettingZooVecEnv(
        lambda: simple_spread_v3.parallel_env(
            N=MPE_AGENTS, max_cycles=MPE_EPISODE_LENGTH, continuous_actions=True
        ),
        num_envs=MPE_NUM_ENVS,
        seed=seed,
    )
    config = HAPPOConfig.harl(
        actor_kind="mlp",
        actor_overrides={"mlp_hidden": MPE_HIDDEN},
        num_envs=MPE_NUM_ENVS,
        rollout_length=MPE_EPISODE_LENGTH,
    )
    return HAPPOTrainer(env, config, seed=seed)


def mpe_time_task(iterations: int, warmup: int, seed: int) -> dict:
    trainer = mpe_trainer(seed)
    for _ in range(warmup):
        trainer.train_iteration()
    start = time.perf_counter()
    for _ in range(iterations):
        trainer.train_iteration()
    wall = time.perf_counter() - start
    timed = trainer.timings[warmup:]
    steps = iterations * MPE_NUM_ENVS * MPE_EPISODE_LENGTH
    return {
        "s_per_iteration": wall / iterations,
        "env_steps_per_s": steps / wall,
        "rollout_s": sum(t["rollout_s"] for t in timed) / iterations,
        "update_s": sum(t["update_s"] for t in timed) / iterations,
    }


def mpe_learn_task(steps: int, marks: list[int], seed: int) -> dict:
    trainer = mpe_trainer(seed)
    per_iteration = MPE_NUM_ENVS * MPE_EPISODE_LENGTH
    iterations = math.ceil(steps / per_iteration)
    start = time.perf_counter()
    for _ in range(iterations):
        trainer.train_iteration()
    wall = time.perf_counter() - start
    rewards = trainer.curves["agent_reward"]  # one entry per episode, MPE_NUM_ENVS per iteration

    def at(mark: int) -> float:
        end = (mark // per_iteration) * MPE_NUM_ENVS
        window = rewards[max(0, end - MARK_ITERATIONS * MPE_NUM_ENVS) : end]
        return float(sum(window) / len(window))

    every = 20 * MPE_NUM_ENVS  # a point every 20 iterations (10,000 steps) for the figure
    curve = [float(sum(rewards[i : i + every]) / every) for i in range(0, len(rewards) - every + 1, every)]
    return {
        "wall_s": wall,
        "env_steps_per_s": iterations * per_iteration / wall,
        "team_reward_at": {str(mark): at(mark) for mark in marks},
        "curve_every_steps": every // MPE_NUM_ENVS * per_iteration,
        "curve": curve,
    }


def machine_task(algos: list[str]) -> dict:
    from benchmarks.machine import machine_peak, profile_update

    _one_thread()
    return {"peak_gflop_per_s": machine_peak() / 1e9, "rows": [profile_update(algo) for algo in algos]}


TASKS = {"train": train_task, "mpe_time": mpe_time_task, "mpe_learn": mpe_learn_task, "machine": machine_task}


def main(argv: list[str]) -> None:
    tree, task, args = Path(argv[0]), argv[1], json.loads(argv[2])
    use_tree(tree)
    print(json.dumps(TASKS[task](**args)))


if __name__ == "__main__":
    main(sys.argv[1:])
