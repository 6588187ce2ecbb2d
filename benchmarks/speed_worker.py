"""One measurement of ``python -m benchmarks.bench speed``, in a fresh process, on one source tree.

``python benchmarks/speed_worker.py TREE TASK ARGS_JSON`` prints one JSON line. The ``mcs`` and
``benchmarks`` packages of ``TREE`` are imported ahead of the installed ``mcs``, so one measurement
runs on the code of any commit that has the names it uses (``mcs.agents.train.train``,
``HAPPOTrainer``, ``HAPPOConfig.harl``, ``PettingZooVecEnv``, ``benchmarks.machine``). Tasks:

- ``train``: one HAPPO run on the crowdsensing network (``algo``, ``episodes``, ``seed``), one thread;
- ``mpe_time``: seconds per iteration of HAPPO on MPE ``simple_spread_v3`` at HARL's preset
  (:func:`mpe_trainer`), ``iterations`` timed after ``warmup``;
- ``mpe_learn``: the same trained to ``steps`` environment-steps, the team reward (the sum over the
  agents of their episode returns) at each of ``marks``;
- ``machine``: :func:`benchmarks.machine.profile_update` of each of ``algos``, the machine's peak, and
  the operations that take most of an update's time (:func:`top_operations`);
- ``actor_pass``: one forward and backward pass of the CKAN users' actor at the update's batch, with
  and without :func:`mcs.core.allocator.keep_freed_memory` (``keep_memory``), and eager or under
  ``torch.compile`` (``compiled``; the compile's seconds reported apart): two levers measured alone.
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
    step, in_env = trainer.env.step, [0.0]

    def timed_step(actions):  # the environments' own step (PettingZoo, mpe2 and the adapter), timed apart
        start = time.perf_counter()
        try:
            return step(actions)
        finally:
            in_env[0] += time.perf_counter() - start

    trainer.env.step = timed_step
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
        "env_step_s": in_env[0] / iterations,
    }


def mpe_learn_task(steps: int, marks: list[int], seed: int) -> dict:
    trainer = mpe_trainer(seed)
    per_iteration = MPE_NUM_ENVS * MPE_EPISODE_LENGTH
    iterations = math.ceil(steps / per_iteration)
    start = time.perf_counter()
    for _ in range(iterations):
        trainer.train_iteration()
    wall = time.perf_counter() - start
    # the team reward of each episode, MPE_NUM_ENVS per iteration: the sum over the agents of their
    # episode returns (HARL's), from the curve's mean over the agents
    rewards = [MPE_AGENTS * value for value in trainer.curves["agent_reward"]]

    def at(mark: int) -> float:
        end = (mark // per_iteration) * MPE_NUM_ENVS
        window = rewards[max(0, end - MARK_ITERATIONS * MPE_NUM_ENVS) : end]
        return float(sum(window) / len(window))

    every = 20 * MPE_NUM_ENVS  # a point every 20 iterations (10,000 steps) for the figure
    curve = [float(sum(rewards[i : i + every]) / every) for i in range(0, len(rewards) - every + 1, every)]
    return {
        "wall_s": wall,
        "env_steps_per_s": iterations * per_iteration / wall,
        "team_reward_first_iteration": float(sum(rewards[:MPE_NUM_ENVS]) / MPE_NUM_ENVS),  # before learning
        "team_reward_at": {str(mark): at(mark) for mark in marks},
        "curve_every_steps": every // MPE_NUM_ENVS * per_iteration,
        "curve": curve,
    }


def top_operations(algo: str, count: int = 8, num_envs: int = 32) -> list[dict]:
    """The ``count`` operations of one profiled update that take the most of its own CPU time
    (``torch.profiler``'s self time), after two warm-up iterations at the figures' settings."""
    from torch.profiler import ProfilerActivity, profile

    from mcs.agents.train import PAPER_EPISODES, TrainingRun

    _one_thread()
    trainer = TrainingRun(algo, episodes=PAPER_EPISODES, seed=0, num_envs=num_envs).trainer
    for _ in range(2):
        trainer.train_iteration()
    trainer.collect()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        trainer.update()
    events = sorted(prof.key_averages(), key=lambda e: e.self_cpu_time_total, reverse=True)
    total = sum(e.self_cpu_time_total for e in events)
    return [
        {
            "name": e.key,
            "self_s": e.self_cpu_time_total / 1e6,
            "share": e.self_cpu_time_total / total,
            "calls": e.count,
        }
        for e in events[:count]
    ]


def machine_task(algos: list[str]) -> dict:
    from benchmarks.machine import machine_peak, profile_update

    _one_thread()
    return {
        "peak_gflop_per_s": machine_peak() / 1e9,
        "rows": [profile_update(algo) for algo in algos],
        "top_operations": {algo: top_operations(algo) for algo in algos},
    }


#: The users' actor at the figures' sizes: 20 observed + 15 relative numbers, 7 actions, 12,800 rows
#: (20 slots x 32 environments x 20 users) in one update batch.
USER_INPUTS, USER_ACTIONS, UPDATE_ROWS = 35, 7, 12_800


def actor_pass_task(keep_memory: bool, compiled: bool, repeats: int = 20) -> dict:
    import statistics

    import torch

    from mcs.agents.happo.config import TUNED_ACTOR
    from mcs.agents.networks import ActorConfig, make_actor

    _one_thread()
    if keep_memory:
        from mcs.core.allocator import keep_freed_memory

        keep_freed_memory()
    torch.manual_seed(0)
    actor = make_actor("ckan", USER_INPUTS, USER_ACTIONS, ActorConfig(**TUNED_ACTOR))
    obs, actions = torch.randn(UPDATE_ROWS, USER_INPUTS), torch.randn(UPDATE_ROWS, USER_ACTIONS)

    def loss(o, a):
        log_prob, entropy = actor.evaluate_actions(o, a)
        return -log_prob.mean() - 0.01 * entropy.mean()

    if compiled:  # a cold compile: inductor's cache in a fresh folder, not what earlier runs left
        import os
        import tempfile

        os.environ["TORCHINDUCTOR_CACHE_DIR"] = tempfile.mkdtemp(prefix="mcs-inductor-")
    objective = torch.compile(loss) if compiled else loss
    start = time.perf_counter()
    objective(obs, actions).backward()  # the first pass (the compile, when compiled)
    first = time.perf_counter() - start
    times = []
    for _ in range(repeats):
        actor.zero_grad(set_to_none=True)
        start = time.perf_counter()
        objective(obs, actions).backward()
        times.append(time.perf_counter() - start)
    return {"pass_s": statistics.median(times), "first_pass_s": first}


TASKS = {
    "train": train_task,
    "mpe_time": mpe_time_task,
    "mpe_learn": mpe_learn_task,
    "machine": machine_task,
    "actor_pass": actor_pass_task,
}


def main(argv: list[str]) -> None:
    tree, task, args = Path(argv[0]), argv[1], json.loads(argv[2])
    use_tree(tree)
    print(json.dumps(TASKS[task](**args)))


if __name__ == "__main__":
    main(sys.argv[1:])
