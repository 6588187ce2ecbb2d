"""How the cost grows with the network: ``python -m benchmarks.scale [--quick] [--out FILE.json]``.

For every number of users K in :data:`USERS` and of UAVs U in :data:`UAVS`, on the scenario of
:func:`scaled_scenario` (the paper's, with the area grown so that the users' density stays the
paper's; every UAV keeps its own band and CPU), on one torch thread:

- the environment steps per second of ``VectorUAVMCS(num_envs=32)`` under random actions (one
  environment-step is one environment advancing one slot), drawn before the clock starts;
- one training iteration of CKAN-HAPPO with the default configuration (32 environments, one episode
  each: the rollout, then the update), rollout and update timed apart, averaged over
  ``iterations`` iterations after a first one that is not timed.

The report (``book/results/bench_scale.json`` and ``.txt``, and the figure ``bench_scale.png``)
gives each time relative to the paper's scenario (K = 20, U = 5), beside the ratio of the numbers
of agents, K + U, which is what "linear in the number of agents" predicts.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from mcs.model.config import ScenarioConfig, at_paper_density

USERS = (20, 50, 100, 200)
UAVS = (5, 10, 20)
NUM_ENVS = 32
DEFAULT_OUT = Path(__file__).resolve().parent.parent / "book" / "results" / "bench_scale.json"


def scaled_scenario(num_users: int, num_uavs: int) -> ScenarioConfig:
    """The paper's scenario with ``num_users`` users and ``num_uavs`` UAVs, each side of the area
    multiplied by ``sqrt(K / 20)`` so that the users per square metre stay the paper's."""
    return ScenarioConfig(**at_paper_density(num_users, num_uavs, keep="users"))


def env_steps_per_second(cfg: ScenarioConfig, episodes: int, seed: int = 0) -> float:
    """Environment-steps per second of VectorUAVMCS(num_envs=32) over ``episodes`` episodes each."""
    from mcs.envs.vector_env import VectorUAVMCS

    env = VectorUAVMCS(cfg, num_envs=NUM_ENVS, seed=seed)
    rng = np.random.default_rng(seed)
    slots = cfg.num_slots
    users = rng.uniform(-1, 1, (episodes * slots, NUM_ENVS, cfg.num_users, env.user_action_dim))
    uavs = rng.uniform(-1, 1, (episodes * slots, NUM_ENVS, cfg.num_uavs, env.uav_action_dim))
    start = time.perf_counter()
    for episode in range(episodes):
        env.reset(seed=seed + episode)
        for slot in range(slots):
            env.step(users[episode * slots + slot], uavs[episode * slots + slot])
    return episodes * slots * NUM_ENVS / (time.perf_counter() - start)


def iteration_seconds(
    cfg: ScenarioConfig, iterations: int, seed: int = 0, method: str = "ckan-happo"
) -> dict[str, float]:
    """Mean seconds of the rollout, of the update and of the critics' part of the update
    (``critic_s``) of one iteration of ``method`` (the first untimed)."""
    from mcs.agents.train import TrainingRun

    run = TrainingRun(method, cfg, episodes=(iterations + 1) * NUM_ENVS, seed=seed, num_envs=NUM_ENVS)
    run.step()  # warm-up: allocations and first-call costs
    timed = []
    while not run.finished:
        run.step()
        timed.append({**run.trainer.timings[-1], "critic_s": run.trainer.last_update["critic_s"]})
    return {key: float(np.mean([t[key] for t in timed])) for key in ("rollout_s", "update_s", "critic_s")}


def bench_scale(
    users=USERS, uavs=UAVS, iterations: int = 2, env_episodes: int = 4, out: Path | None = DEFAULT_OUT
) -> list[dict]:
    """Every (K, U): the environment's steps per second and the iteration's times; with ``out``, the
    report and the figure are written beside it."""
    import torch

    torch.set_num_threads(1)
    rows = []
    for num_users in users:
        for num_uavs in uavs:
            cfg = scaled_scenario(num_users, num_uavs)
            times = iteration_seconds(cfg, iterations)
            rows.append(
                {
                    "users": num_users,
                    "uavs": num_uavs,
                    "agents": num_users + num_uavs,
                    "area_m": cfg.area_x_m,
                    "env_steps_per_s": env_steps_per_second(cfg, env_episodes),
                    **times,
                    "iteration_s": times["rollout_s"] + times["update_s"],
                }
            )
            print(_line(rows[-1], rows[0]), flush=True)
    if out is not None:
        from mcs.experiments import write_report

        lines = [
            f"cost against the network's size: CKAN-HAPPO, {NUM_ENVS} environments, one torch thread",
            "K users, U UAVs, area side sqrt(K / 20) km; times relative to the first row",
            *map(lambda row: _line(row, rows[0]), rows),
        ]
        settings = {"iterations": iterations, "env_episodes": env_episodes, "num_envs": NUM_ENVS}
        write_report(out, {"settings": settings, "rows": rows}, lines)
        draw(rows, Path(out).with_suffix(".png"))
    return rows


def _line(row: dict, base: dict) -> str:
    return (
        f"K={row['users']:>3} U={row['uavs']:>2}  agents x{row['agents'] / base['agents']:5.2f}  "
        f"iteration {row['iteration_s']:6.2f} s (x{row['iteration_s'] / base['iteration_s']:5.2f}; rollout "
        f"{row['rollout_s']:5.2f} s, update {row['update_s']:5.2f} s)  "
        f"env {row['env_steps_per_s']:8.0f} steps/s "
        f"(x{base['env_steps_per_s'] / row['env_steps_per_s']:5.2f} slower)"
    )


def draw(rows: list[dict], out: Path) -> None:
    """The iteration's time and the environment's time per step against the number of agents, both
    relative to the first row, with the line "linear in the number of agents"; written atomically."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from mcs.core.atomic import write_atomic

    base = rows[0]
    fig = Figure(figsize=(7.5, 4.2), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    agents = np.array([row["agents"] / base["agents"] for row in rows])
    for key, label, marker in (
        ("iteration_s", "one CKAN-HAPPO iteration", "o"),
        ("env_step_s", "one environment-step", "s"),
    ):
        values = [
            row["iteration_s"] / base["iteration_s"]
            if key == "iteration_s"
            else base["env_steps_per_s"] / row["env_steps_per_s"]
            for row in rows
        ]
        ax.scatter(agents, values, marker=marker, label=label)
    line = np.array([1.0, agents.max()])
    ax.plot(line, line, "k--", lw=1, label="linear in the number of agents")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks([1, 2, 4, 8], ["1", "2", "4", "8"])
    ax.set_xticks([], minor=True)
    ax.set_xlabel("number of agents K + U, relative to the paper's 25")
    ax.set_ylabel("time, relative to the paper's scenario")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    write_atomic(out, lambda handle: fig.savefig(handle, format="png"), binary=True)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.scale", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="K in (20, 50), U in (5, 10), no report")
    parser.add_argument("--iterations", type=int, default=2, help="timed training iterations per point")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON report (.txt and .png beside it)")
    args = parser.parse_args(argv)
    if args.quick:
        bench_scale((20, 50), (5, 10), iterations=1, env_episodes=1, out=None)
    else:
        bench_scale(iterations=args.iterations, out=args.out)


if __name__ == "__main__":
    main()
