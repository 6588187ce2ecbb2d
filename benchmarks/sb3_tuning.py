"""The tuning record of the SB3 PPO baseline: ``python -m benchmarks.bench sb3-tune``.

HAPPO's configuration was chosen from about ten training runs of MLP-HAPPO (seed 0, 4000 episodes,
the list in the :class:`mcs.agents.happo.HAPPOConfig` docstring). The SB3 baseline gets the same budget:
:data:`SB3_CANDIDATES` holds eleven configurations of :func:`mcs.baselines.sb3.train_sb3_ppo` (the
default and ten one-change variants of it), each trained for the environment steps of 4000
episodes at seed 0 and evaluated like every run of the project (mean action, the figures' number of
held-out episodes, validation episodes only). The report says which is best; the figures use the default.

Each candidate is a job of :mod:`mcs.experiments` (SB3 PPO with the candidate's keyword arguments
as its trainer overrides), trained and scored by :func:`mcs.experiments.run_job` in ``jobs``
processes (:func:`mcs.experiments.run_all`); a candidate's ``wall_s`` is its job's (training and
evaluation).
"""

from __future__ import annotations

import time
from pathlib import Path

from benchmarks.bench_train import benchmark_budget
from mcs.experiments import Job, make_job, run_all, run_job, write_report
from mcs.model.config import ScenarioConfig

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


def _candidate_kwargs(name: str) -> dict:
    from mcs.baselines.sb3 import DEFAULT_LOG_STD_INIT

    kwargs = dict(SB3_CANDIDATES[name])
    if "policy_kwargs" in kwargs:  # on top of the default policy_kwargs, which train_sb3_ppo would replace
        kwargs["policy_kwargs"] = {"log_std_init": DEFAULT_LOG_STD_INIT, **kwargs["policy_kwargs"]}
    return kwargs


def run_candidate(task: tuple[str, Job]) -> dict:
    """Train and evaluate one candidate: ``(name, job)`` -> its row of the report."""
    name, job = task
    row = {"name": name, "kwargs": SB3_CANDIDATES[name], "episodes": job.spec.episodes, "seed": job.seed}
    start = time.perf_counter()
    try:
        record, _, _ = run_job(job, splits=("validation",))
    except ValueError as exc:  # torch's Normal refuses NaN means: the run diverged, which is a result too
        if "invalid values" not in str(exc):
            raise
        return {
            **row,
            "wall_s": time.perf_counter() - start,
            "diverged": True,
            "processed_mbit": None,
            "processed_mbit_ci95": None,
            "violation_rate": None,
        }
    result = record["validation"]
    return {
        **row,
        "wall_s": record["wall_s"],
        "diverged": False,
        "processed_mbit": result["processed_mbit_mean"],
        "processed_mbit_ci95": result["processed_mbit_ci95"],
        "violation_rate": result["violation_rate"],
    }


def _lines(rows: list[dict], best: dict | None, episodes: int, seed: int, eval_episodes: int) -> list[str]:
    lines = [
        f"SB3 PPO tuning: paper scenario, {episodes} episodes ({episodes * ScenarioConfig().num_slots} "
        f"env-steps), seed {seed}, mean action on {eval_episodes} validation episodes"
    ]
    for row in rows:
        if row["diverged"]:
            lines.append(f"  {row['name']:<28} diverged (NaN policy) after {row['wall_s']:5.0f} s")
            continue
        lines.append(
            f"  {row['name']:<28} {row['processed_mbit']:7.1f} +- {row['processed_mbit_ci95']:5.1f} Mbit, "
            f"violation rate {row['violation_rate']:.3f}, {row['wall_s']:5.0f} s"
        )
    lines.append(f"  best: {best['name'] if best else 'none (every candidate diverged)'}")
    return lines


def tune_sb3(
    episodes: int = TUNING_EPISODES,
    seed: int = 0,
    jobs: int = 2,
    out: Path | str | None = None,
    names: tuple[str, ...] | None = None,
) -> list[dict]:
    """Run the candidates (``names``: a subset) in ``jobs`` processes; print, optionally write, return."""
    names = tuple(SB3_CANDIDATES) if names is None else tuple(names)
    unknown = [n for n in names if n not in SB3_CANDIDATES]
    if unknown:
        raise ValueError(f"unknown SB3 candidate(s) {unknown}; known: {list(SB3_CANDIDATES)}")
    budget = benchmark_budget("sb3-tuning", episodes)
    tasks = [(name, make_job("sb3-ppo", seed, budget, trainer=_candidate_kwargs(name))) for name in names]
    rows = run_all(run_candidate, tasks, jobs, fresh_workers=True)
    finished = [row for row in rows if not row["diverged"]]
    best = max(finished, key=lambda row: row["processed_mbit"]) if finished else None
    lines = _lines(rows, best, episodes, seed, budget.eval_episodes)
    print("\n".join(lines), flush=True)
    if out is not None:
        write_report(
            out,
            {
                "episodes": episodes,
                "seed": seed,
                "eval_episodes": budget.eval_episodes,
                "rows": rows,
                "best": best["name"] if best else None,
            },
            lines,
        )
    return rows
