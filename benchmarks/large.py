"""What the large network costs to train: ``python -m benchmarks.large [--iterations N] [--out FILE.json]``.

One training iteration (32 environments, one episode each: the rollout, then the update) of every
learned method, on one torch thread, at the paper's scenario and at the large network
(:data:`mcs.model.config.LARGE_NETWORK`), and there with the compact state (``compact_state``), each
averaged over ``iterations`` iterations after a first one
that is not timed (:func:`benchmarks.scale.iteration_seconds`), with the critics' part of the update
and the size of what the critics read (the global state) and hold. The report
(``book/results/bench_large.json`` and ``.txt``) gives the hours one paper-budget job of each method
would take at that rate, and the ratio of the two scenarios' times, measured side by side.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from benchmarks.scale import NUM_ENVS, iteration_seconds
from mcs.experiments import BUDGETS, LEARNED_METHODS
from mcs.model.config import LARGE_NETWORK, ScenarioConfig

DEFAULT_OUT = Path(__file__).resolve().parent.parent / "book" / "results" / "bench_large.json"
# the large network also with the compact state (mcs.model.layout), which shrinks what every critic reads
SCENARIOS = {"paper": {}, "large": LARGE_NETWORK, "large-compact": {**LARGE_NETWORK, "compact_state": True}}


def bench_large(methods=LEARNED_METHODS, iterations: int = 2, out: Path | None = DEFAULT_OUT) -> list[dict]:
    """Every method at both scenarios: the iteration's rollout and update seconds, and the hours of one
    paper-budget job's training at that rate; with ``out``, the report is written there."""
    import torch

    torch.set_num_threads(1)
    spec = BUDGETS["paper"]
    job_iterations = -(-spec.episodes // spec.num_envs)  # ceil, as mcs.agents.train counts them
    rows = []
    for method in methods:
        for scenario, overrides in SCENARIOS.items():
            cfg = ScenarioConfig(**overrides)
            times = iteration_seconds(cfg, iterations, method=method)
            seconds = times["rollout_s"] + times["update_s"]
            rows.append(
                {
                    "method": method,
                    "scenario": scenario,
                    **times,
                    "iteration_s": seconds,
                    "job_training_hours": seconds * job_iterations / 3600,
                    **critic_size(cfg),
                }
            )
            print(_line(rows[-1]), flush=True)
    if out is not None:
        from mcs.experiments import write_report

        lines = [
            f"one training iteration ({NUM_ENVS} environments), one torch thread; a paper-budget job trains "
            f"{job_iterations} iterations",
            *map(_line, rows),
        ]
        settings = {
            "iterations": iterations,
            "num_envs": NUM_ENVS,
            "job_iterations": job_iterations,
            "large": LARGE_NETWORK,
        }
        write_report(out, {"settings": settings, "rows": rows}, lines)
    return rows


def critic_size(cfg: ScenarioConfig) -> dict[str, int]:
    """The global state's length and the per-agent critics' parameters at ``cfg`` (the trainer's
    defaults: one critic per agent, each reading the whole state)."""
    from mcs.agents.happo import HAPPOConfig
    from mcs.agents.happo.critics import StackedCritics
    from mcs.model.layout import ObsLayout

    state_dim = ObsLayout.from_config(cfg).state_dim
    critics = StackedCritics(cfg.num_users + cfg.num_uavs, state_dim, HAPPOConfig().critic_hidden)
    return {"state_dim": state_dim, "critic_parameters": critics.num_parameters()}


def _line(row: dict) -> str:
    return (
        f"{row['method']:<11} {row['scenario']:<13} iteration {row['iteration_s']:6.2f} s (rollout "
        f"{row['rollout_s']:5.2f} s, update {row['update_s']:6.2f} s, of it the critics "
        f"{row['critic_s']:6.2f} s)  one job's training {row['job_training_hours']:5.2f} h; state "
        f"{row['state_dim']}, critics' parameters {row['critic_parameters']:,}"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.large", description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=2, help="timed training iterations per point")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON report (.txt beside it)")
    args = parser.parse_args(argv)
    bench_large(iterations=args.iterations, out=args.out)


if __name__ == "__main__":
    main()
