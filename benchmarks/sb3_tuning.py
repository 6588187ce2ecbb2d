"""The tuning record of the SB3 PPO baseline: ``python -m benchmarks.bench sb3-tune``.

HAPPO's configuration was chosen from about ten training runs of MLP-HAPPO (seed 0, 4000 episodes,
the list in the :class:`mcs.happo.HAPPOConfig` docstring). The SB3 baseline gets the same budget:
:data:`SB3_CANDIDATES` holds eleven configurations of :func:`mcs.sb3_baseline.train_sb3_ppo` (the
default and ten one-change variants of it), each trained for the environment steps of 4000
episodes at seed 0 and evaluated like every run of the project (mean action, 64 held-out
episodes). The report says which is best; the figures use the default.
"""

from __future__ import annotations

import time
from pathlib import Path

from mcs.config import ScenarioConfig

# name -> keyword arguments of train_sb3_ppo on top of its defaults
SB3_CANDIDATES: dict[str, dict] = {
    "default": {},
    "no reward normalisation": {"normalize_reward": False},
    "SB3's initial std 1.0": {"policy_kwargs": {"log_std_init": 0.0}},
    "learning rate 1e-4": {"learning_rate": 1e-4},
    "learning rate 1e-3": {"learning_rate": 1e-3},
    "16 episodes per rollout": {"n_steps": 320},
    "minibatch 256": {"batch_size": 256},
    "5 epochs": {"n_epochs": 5},
    "entropy coefficient 0.01": {"ent_coef": 0.01},
    "gamma 0.9": {"gamma": 0.9},
    "hidden layers 256 x 256": {"policy_kwargs": {"net_arch": [256, 256]}},
}
TUNING_EPISODES = 4000
EVAL_EPISODES = 64


def _candidate_kwargs(name: str) -> dict:
    from mcs.sb3_baseline import DEFAULT_LOG_STD_INIT

    kwargs = dict(SB3_CANDIDATES[name])
    if "policy_kwargs" in kwargs:  # on top of the default policy_kwargs, which train_sb3_ppo would replace
        kwargs["policy_kwargs"] = {"log_std_init": DEFAULT_LOG_STD_INIT, **kwargs["policy_kwargs"]}
    return kwargs


def run_candidate(task: tuple[str, int, int]) -> dict:
    """Train and evaluate one candidate: ``(name, episodes, seed)`` -> its row of the report."""
    from mcs.evaluate import evaluate
    from mcs.sb3_baseline import train_sb3_ppo

    name, episodes, seed = task
    cfg = ScenarioConfig()
    row = {"name": name, "kwargs": SB3_CANDIDATES[name], "episodes": episodes, "seed": seed}
    start = time.perf_counter()
    try:
        policy = train_sb3_ppo(cfg, total_env_steps=episodes * cfg.num_slots, seed=seed, **_candidate_kwargs(name))
    except ValueError as exc:  # torch's Normal refuses NaN means: the run diverged, which is a result too
        if "invalid values" not in str(exc):
            raise
        return {**row, "wall_s": time.perf_counter() - start, "diverged": True, "processed_mbit": None,
                "processed_mbit_ci95": None, "violation_rate": None}
    wall = time.perf_counter() - start
    result = evaluate(policy, cfg, episodes=EVAL_EPISODES)
    return {**row, "wall_s": wall, "diverged": False, "processed_mbit": result["processed_mbit_mean"],
            "processed_mbit_ci95": result["processed_mbit_ci95"], "violation_rate": result["violation_rate"]}


def tune_sb3(episodes: int = TUNING_EPISODES, seed: int = 0, jobs: int = 2, out: Path | str | None = None,
             names: tuple[str, ...] | None = None) -> list[dict]:
    """Run the candidates (``names``: a subset) in ``jobs`` processes; print, optionally write, return."""
    names = tuple(SB3_CANDIDATES) if names is None else tuple(names)
    unknown = [n for n in names if n not in SB3_CANDIDATES]
    if unknown:
        raise ValueError(f"unknown SB3 candidate(s) {unknown}; known: {list(SB3_CANDIDATES)}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    tasks = [(name, episodes, seed) for name in names]
    if jobs == 1:
        rows = [run_candidate(task) for task in tasks]
    else:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(jobs, maxtasksperchild=1) as pool:
            rows = list(pool.imap(run_candidate, tasks))
    finished = [row for row in rows if not row["diverged"]]
    best = max(finished, key=lambda row: row["processed_mbit"]) if finished else None
    lines = [f"SB3 PPO tuning: paper scenario, {episodes} episodes ({episodes * ScenarioConfig().num_slots} "
             f"env-steps), seed {seed}, mean action on {EVAL_EPISODES} held-out episodes"]
    for row in rows:
        if row["diverged"]:
            lines.append(f"  {row['name']:<28} diverged (NaN policy) after {row['wall_s']:5.0f} s")
            continue
        lines.append(f"  {row['name']:<28} {row['processed_mbit']:7.1f} +- {row['processed_mbit_ci95']:5.1f} Mbit, "
                     f"violation rate {row['violation_rate']:.3f}, {row['wall_s']:5.0f} s")
    lines.append(f"  best: {best['name'] if best else 'none (every candidate diverged)'}")
    print("\n".join(lines), flush=True)
    if out is not None:
        from mcs.experiments import write_report

        write_report(out, {"episodes": episodes, "seed": seed, "rows": rows, "best": best["name"] if best else None},
                     lines)
    return rows
