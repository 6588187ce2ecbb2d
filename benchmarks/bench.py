"""Benchmarks, run as scripts: ``python -m benchmarks.bench env`` (and further subcommands).

``env``: environment-steps per second (num_envs x slots stepped / wall time) of
:class:`~mcs.envs.vector_env.VectorUAVMCS` for ``num_envs`` in {1, 16, 64, 256} at the paper scenario,
and the same for the PettingZoo view (:class:`~mcs.envs.pettingzoo_env.UAVMCSEnv`; one instance per
environment, stepped one after another, since a PettingZoo env holds one network). Actions are
drawn uniformly in [-1, 1] before the clock starts, so the table measures the environment only.
Measure on one core: ``OMP_NUM_THREADS=1 python -m benchmarks.bench env``.

``sb3``: the two ways to give SB3 PPO its 8 parallel copies of
:class:`~mcs.envs.centralized_env.CentralizedEnv`, side by side in one run: SB3's ``DummyVecEnv`` of
8 ``CentralizedEnv`` objects (stepped one by one in Python) against
:class:`~mcs.baselines.sb3.CentralizedVecEnv` (one ``VectorUAVMCS(num_envs=8)``).
It times random-action stepping alone, then whole PPO training runs of the same model
(:func:`~mcs.baselines.sb3.build_ppo`, one torch thread) on each, and prints the ratios.

Each subcommand is one function (``bench_env``) plus one ``_add_*_parser`` that registers it in
:func:`build_parser`; a new benchmark adds its own pair.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from mcs.model.config import ScenarioConfig

DEFAULT_NUM_ENVS = (1, 16, 64, 256)


def _time_vector(cfg: ScenarioConfig, num_envs: int, episodes: int, seed: int) -> float:
    """Environment-steps per second of VectorUAVMCS over ``episodes`` episodes (resets included)."""
    from mcs.envs.vector_env import VectorUAVMCS

    env = VectorUAVMCS(cfg, num_envs=num_envs, seed=seed)
    rng = np.random.default_rng(seed)
    slots = cfg.num_slots
    user_actions = rng.uniform(-1.0, 1.0, (slots, num_envs, cfg.num_users, env.user_action_dim))
    uav_actions = rng.uniform(-1.0, 1.0, (slots, num_envs, cfg.num_uavs, env.uav_action_dim))
    env.reset()
    for n in range(slots):  # warm-up episode
        env.step(user_actions[n], uav_actions[n])
    start = time.perf_counter()
    for _ in range(episodes):
        env.reset()
        for n in range(slots):
            env.step(user_actions[n], uav_actions[n])
    elapsed = time.perf_counter() - start
    return episodes * slots * num_envs / elapsed


def _time_pettingzoo(cfg: ScenarioConfig, num_envs: int, episodes: int, seed: int) -> float:
    """Environment-steps per second of ``num_envs`` UAVMCSEnv instances stepped one after another."""
    from mcs.envs.pettingzoo_env import UAVMCSEnv

    envs = [UAVMCSEnv(cfg, seed=seed + i) for i in range(num_envs)]
    agents = envs[0].possible_agents
    rng = np.random.default_rng(seed)
    slots = cfg.num_slots
    dims = {agent: envs[0].action_space(agent).shape[0] for agent in agents}
    pool = [
        {agent: rng.uniform(-1.0, 1.0, dims[agent]).astype(np.float32) for agent in agents}
        for _ in range(slots)
    ]
    for env in envs:  # warm-up episode
        env.reset()
        for n in range(slots):
            env.step(pool[n])
    start = time.perf_counter()
    for _ in range(episodes):
        for env in envs:
            env.reset()
            for n in range(slots):
                env.step(pool[n])
    elapsed = time.perf_counter() - start
    return episodes * slots * num_envs / elapsed


def bench_env(
    num_envs: tuple[int, ...] = DEFAULT_NUM_ENVS,
    min_steps: int = 50_000,
    pettingzoo_min_steps: int = 5_000,
    seed: int = 0,
    cfg: ScenarioConfig | None = None,
    pettingzoo: bool = True,
) -> list[dict]:
    """Print and return the table of environment-steps per second.

    Each row times whole episodes (resets included) until at least ``min_steps`` environment-steps
    (``pettingzoo_min_steps`` for the PettingZoo view) have run.
    """
    cfg = ScenarioConfig() if cfg is None else cfg
    threads = os.environ.get("OMP_NUM_THREADS", "unset")
    print(
        f"environment benchmark: K={cfg.num_users} users, U={cfg.num_uavs} UAVs, N={cfg.num_slots} slots, "
        f"OMP_NUM_THREADS={threads}"
    )
    print(f"{'view':<12}{'num_envs':>10}{'env-steps/s':>16}{'slots/s':>12}")
    rows = []
    for n in num_envs:
        episodes = max(1, -(-min_steps // (n * cfg.num_slots)))
        rate = _time_vector(cfg, n, episodes, seed)
        rows.append({"view": "vector", "num_envs": n, "env_steps_per_s": rate})
        print(f"{'vector':<12}{n:>10}{rate:>16,.0f}{rate / n:>12,.0f}", flush=True)
    if pettingzoo:
        for n in num_envs:
            episodes = max(1, -(-pettingzoo_min_steps // (n * cfg.num_slots)))
            rate = _time_pettingzoo(cfg, n, episodes, seed)
            rows.append({"view": "pettingzoo", "num_envs": n, "env_steps_per_s": rate})
            print(f"{'pettingzoo':<12}{n:>10}{rate:>16,.0f}{rate / n:>12,.0f}", flush=True)
    return rows


def _sb3_envs(cfg: ScenarioConfig, num_envs: int, seed: int) -> dict:
    """The two VecEnvs that ``bench_sb3`` compares, built fresh."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    from mcs.baselines.sb3 import CentralizedVecEnv
    from mcs.envs.centralized_env import CentralizedEnv

    return {
        "DummyVecEnv": make_vec_env(
            CentralizedEnv, n_envs=num_envs, seed=seed, env_kwargs={"cfg": cfg}, vec_env_cls=DummyVecEnv
        ),
        "CentralizedVecEnv": CentralizedVecEnv(cfg, num_envs=num_envs, seed=seed),
    }


def bench_sb3(
    num_envs: int = 8,
    step_episodes: int = 50,
    train_steps: int = 32_000,
    seed: int = 0,
    cfg: ScenarioConfig | None = None,
    out: Path | str | None = None,
) -> dict:
    """Print and return env-steps per second of both SB3 environments, stepping and training.

    With ``out``, the rows go to that JSON file (with the commit, the machine and the settings) and the
    printed lines to the ``.txt`` file beside it, both written atomically.
    """
    import torch

    from benchmarks.bench_train import say
    from mcs.baselines.sb3 import build_ppo

    torch.set_num_threads(1)
    cfg = ScenarioConfig() if cfg is None else cfg
    lines: list[str] = []
    say(
        lines,
        f"SB3 environment benchmark: K={cfg.num_users}, U={cfg.num_uavs}, N={cfg.num_slots}, "
        f"{num_envs} copies, 1 torch thread",
    )
    rows: dict = {}
    for name, env in _sb3_envs(cfg, num_envs, seed).items():
        rng = np.random.default_rng(seed)
        actions = rng.uniform(-1.0, 1.0, (cfg.num_slots, num_envs) + env.action_space.shape).astype(
            np.float32
        )
        env.reset()
        start = time.perf_counter()
        for _ in range(step_episodes):
            for n in range(cfg.num_slots):  # the VecEnv resets itself at the end of each episode
                env.step(actions[n])
        rows[name] = {
            "step_env_steps_per_s": step_episodes * cfg.num_slots * num_envs / (time.perf_counter() - start)
        }
        env.close()
    for name, env in _sb3_envs(cfg, num_envs, seed).items():
        model = build_ppo(env, cfg, seed)
        start = time.perf_counter()
        model.learn(total_timesteps=train_steps)
        rows[name]["train_env_steps_per_s"] = model.num_timesteps / (time.perf_counter() - start)
        env.close()
    for key, label in (
        ("step_env_steps_per_s", "stepping"),
        ("train_env_steps_per_s", f"PPO training ({train_steps} env-steps)"),
    ):
        dummy, vector = rows["DummyVecEnv"][key], rows["CentralizedVecEnv"][key]
        say(
            lines,
            f"  {label:<36} DummyVecEnv {dummy:>9,.0f}  CentralizedVecEnv {vector:>9,.0f} env-steps/s"
            f"  ratio {vector / dummy:.2f}x",
        )
    if out is not None:
        from mcs.experiments import write_report

        settings = {
            "num_envs": num_envs,
            "step_episodes": step_episodes,
            "train_steps": train_steps,
            "seed": seed,
        }
        write_report(out, {"settings": settings, "scenario": cfg.to_dict(), "rows": rows}, lines)
    return rows


def _add_sb3_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "sb3", help="SB3 PPO: DummyVecEnv of CentralizedEnv against CentralizedVecEnv"
    )
    parser.add_argument("--num-envs", type=int, default=8)
    parser.add_argument("--step-episodes", type=int, default=50, help="episodes of random-action stepping")
    parser.add_argument("--train-steps", type=int, default=32_000, help="env-steps of each PPO training run")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="JSON report (and .txt beside it)")
    parser.set_defaults(
        func=lambda args: bench_sb3(
            args.num_envs, args.step_episodes, args.train_steps, args.seed, None, args.out
        )
    )


def _add_sb3_tune_parser(subparsers) -> None:
    from benchmarks.sb3_tuning import SB3_CANDIDATES, TUNING_EPISODES, tune_sb3

    parser = subparsers.add_parser(
        "sb3-tune", help="the SB3 PPO baseline's tuning runs (benchmarks.sb3_tuning)"
    )
    parser.add_argument("--episodes", type=int, default=TUNING_EPISODES)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2, help="processes")
    parser.add_argument("--only", nargs="+", choices=list(SB3_CANDIDATES), default=None, help="a subset")
    parser.add_argument("--out", type=Path, default=None, help="JSON report (and .txt beside it)")
    parser.set_defaults(func=lambda args: tune_sb3(args.episodes, args.seed, args.jobs, args.out, args.only))


def _add_env_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "env", help="environment-steps per second of the vector and PettingZoo envs"
    )
    parser.add_argument("--num-envs", type=int, nargs="+", default=list(DEFAULT_NUM_ENVS))
    parser.add_argument("--min-steps", type=int, default=50_000, help="env-steps timed per vector row")
    parser.add_argument(
        "--pettingzoo-min-steps", type=int, default=5_000, help="env-steps per PettingZoo row"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-pettingzoo", action="store_true", help="skip the PettingZoo rows")
    parser.set_defaults(
        func=lambda args: bench_env(
            tuple(args.num_envs),
            args.min_steps,
            args.pettingzoo_min_steps,
            args.seed,
            None,
            not args.no_pettingzoo,
        )
    )


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m benchmarks.bench`` parser: one subcommand per benchmark."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench", description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest="command", required=True)
    _add_env_parser(subparsers)
    _add_sb3_parser(subparsers)
    _add_sb3_tune_parser(subparsers)
    from benchmarks.bench_train import add_train_parser
    from benchmarks.machine import add_machine_parser
    from benchmarks.speed import add_speed_parser

    add_train_parser(subparsers)
    add_machine_parser(subparsers)
    add_speed_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    args.func(args)


if __name__ == "__main__":
    main()
