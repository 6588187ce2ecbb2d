"""``python -m benchmarks.bench train``: speed and learning of the HAPPO trainer at the paper scenario.

Modes: ``--quick`` runs sections 1-3 with short runs in section 3 (about a minute); without flags
section 3 trains for the whole budget (a few minutes, SB3 PPO evaluated too); ``--report`` adds the
learning report (section 4) and takes section 3's HAPPO speed from its runs.

Timing:

1. wall and CPU time of one training iteration (rollout of ``num_envs`` episodes + update) for
   every HAPPO variant, and the time a run of the figures' budget takes at that rate;
2. the actors' training step (forward + backward + Adam) at the batch sizes the update uses
   (the shared user network sees ``T * E * K`` samples per epoch, each UAV network ``T * E``),
   CKAN against CNN and against the parameter-matched MLP head (``cnn-kanmatched``); then the
   networks' own benchmark (:func:`benchmarks.networks_bench.bench_networks`, batch 320);
3. environment steps per second of a whole CKAN-HAPPO training run and of SB3 ``PPO`` on
   :class:`mcs.envs.centralized_env.CentralizedEnv` for the same number of environment steps, with
   the ratio (and SB3's mean-action evaluation).

4. Learning report (``--report``, long: every variant x ``--seeds`` seeds at the figures' budget):
mean-action evaluation on held-out seeds (:data:`mcs.envs.evaluate.EVAL_SEED`) of the trained policy
against the untrained policy, the random policy, the heuristic and SB3 PPO; the violation rate; and
the convergence check (averaged over windows of 200 episodes, the processed-Mbit training curve
changes by less than 2% over the last 20% of training). Its runs are jobs (:func:`learning_jobs`)
that :func:`mcs.experiments.run_job` trains and scores on the validation episodes only, in
``--jobs`` processes; a run's wall and CPU seconds are its job's (training and that evaluation).

Results go to ``book/results/bench_train.json`` and ``.txt`` (:func:`mcs.experiments.write_report`).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import torch

from mcs.analysis.convergence import CONVERGENCE_TOLERANCE, CONVERGENCE_WINDOW, convergence_change
from mcs.experiments import (
    BUDGETS,
    DEFAULT_RESULTS_DIR,
    Budget,
    Job,
    make_job,
    run_all,
    run_job,
    write_report,
)
from mcs.model.config import ScenarioConfig

VARIANTS = ("ckan-happo", "cnn-happo", "mlp-happo", "cnnmatched-happo")
DEFAULT_OUT = DEFAULT_RESULTS_DIR / "bench_train.json"
TIME_LIMIT_S = 180.0  # a CKAN-HAPPO run of the figures' budget in at most 3 minutes on one core
EVAL_EPISODES = BUDGETS["paper"].eval_episodes  # held-out episodes of every evaluation, as in the figures


def say(lines: list[str], text: str = "") -> None:
    """Print ``text`` and keep it in ``lines`` (the report's .txt)."""
    print(text, flush=True)
    lines.append(text)


def time_iterations(algo: str, cfg: ScenarioConfig | None = None, iterations: int = 3, seed: int = 0) -> dict:
    """Seconds per training iteration (after one warm-up iteration): wall, CPU, rollout and update."""
    from mcs.agents.train import TrainingRun

    run = TrainingRun(algo, cfg, episodes=10**9, seed=seed)
    run.step()
    wall, cpu = [], []
    for _ in range(iterations):
        w, c = time.perf_counter(), time.process_time()
        run.step()
        wall.append(time.perf_counter() - w)
        cpu.append(time.process_time() - c)
    timings = run.trainer.timings[1:]
    return {
        "wall_s": float(np.mean(wall)),
        "cpu_s": float(np.mean(cpu)),
        "rollout_s": float(np.mean([t["rollout_s"] for t in timings])),
        "update_s": float(np.mean([t["update_s"] for t in timings])),
        "num_envs": run.config.num_envs,
        "episodes_per_iteration": run.config.num_envs,
    }


def time_actor_steps(cfg: ScenarioConfig | None = None, rounds: int = 5) -> dict:
    """Microseconds of one actor training step at the update's batch sizes (fastest of ``rounds``)."""
    from mcs.agents.happo import HAPPOConfig
    from mcs.agents.networks import make_actor
    from mcs.agents.policy import user_input_features
    from mcs.model.layout import ObsLayout

    cfg = ScenarioConfig() if cfg is None else cfg
    config = HAPPOConfig()
    actor_config = config.actor_config()
    K, N = cfg.num_users, cfg.num_slots
    layout = ObsLayout.from_config(cfg)
    features = user_input_features(cfg, config.actor_relative_features).get("user")
    user_obs = (
        layout.user_obs_dim + (features.extra_dim if features else 0) + (K if config.agent_one_hot else 0)
    )
    shapes = {
        "user (shared network)": (user_obs, layout.user_action_dim, N * config.num_envs * K),
        "uav (one network)": (layout.uav_obs_dim, layout.uav_action_dim, N * config.num_envs),
    }
    generator = torch.Generator().manual_seed(0)
    out = {}
    for label, (obs_dim, act_dim, batch) in shapes.items():
        obs = torch.rand(batch, obs_dim, generator=generator)
        actions = torch.randn(batch, act_dim, generator=generator)
        adv = torch.randn(batch, generator=generator)
        times, params = {}, {}
        for kind in ("cnn", "ckan", "cnn-kanmatched", "mlp"):
            actor = make_actor(kind, obs_dim, act_dim, actor_config)
            optimizer = torch.optim.Adam(actor.parameters(), lr=1e-4)
            best = float("inf")
            for _ in range(rounds + 1):
                start = time.perf_counter()
                log_prob, _ = actor.evaluate_actions(obs, actions)
                loss = -(log_prob * adv).mean()
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                best = min(best, time.perf_counter() - start)
            times[kind] = best * 1e6
            params[kind] = actor.num_parameters()
        out[label] = {
            "batch": batch,
            "obs_dim": obs_dim,
            "act_dim": act_dim,
            "us": times,
            "params": params,
            "ckan_over_cnn": times["ckan"] / times["cnn"],
            "ckan_over_matched": times["ckan"] / times["cnn-kanmatched"],
        }
    return out


def env_steps_per_second(algo: str = "ckan-happo", episodes: int = 320, seed: int = 0) -> dict:
    """Environment steps per second of a whole (short) training run."""
    from mcs.agents.train import train

    cfg = ScenarioConfig()
    start = time.perf_counter()
    result = train(algo, cfg, episodes=episodes, seed=seed)
    wall = time.perf_counter() - start
    return {
        "episodes": episodes,
        "env_steps": episodes * cfg.num_slots,
        "wall_s": wall,
        "env_steps_per_s": episodes * cfg.num_slots / wall,
        "train_wall_s": result.wall_s,
    }


def sb3_run(env_steps: int, seed: int = 0, evaluate_policy: bool = False) -> dict:
    """SB3 PPO on CentralizedEnv for ``env_steps`` steps: its speed (and evaluation)."""
    from mcs.baselines.sb3 import train_sb3_ppo
    from mcs.envs.evaluate import evaluate

    start = time.perf_counter()
    policy = train_sb3_ppo(None, total_env_steps=env_steps, seed=seed)
    wall = time.perf_counter() - start
    out = {"env_steps": env_steps, "wall_s": wall, "env_steps_per_s": env_steps / wall}
    if evaluate_policy:
        result = evaluate(policy, None, episodes=EVAL_EPISODES)
        out.update(processed_mbit=result["processed_mbit_mean"], violation_rate=result["violation_rate"])
    return out


def benchmark_budget(name: str, episodes: int) -> Budget:
    """The figures' budget (its evaluation episodes) with ``episodes`` training episodes in the
    trainer's default number of environments: the budget of a benchmark's training runs."""
    from mcs.agents.happo import HAPPOConfig

    return dataclasses.replace(
        BUDGETS["paper"], name=name, episodes=episodes, num_envs=HAPPOConfig().num_envs
    )


def learning_jobs(variants: tuple[str, ...], seeds: int, episodes: int) -> list[Job]:
    """The learning report's runs: every variant on seeds ``0 .. seeds - 1`` at the paper scenario."""
    budget = benchmark_budget("bench-train", episodes)
    return [make_job(algo, seed, budget) for algo in variants for seed in range(seeds)]


def learning_run(job: Job) -> dict:
    """Train and score one run on the validation episodes (:func:`mcs.experiments.run_job`), and
    score its untrained policy (the same seed's initial networks) on the same episodes."""
    from mcs.agents.train import TrainingRun
    from mcs.envs.evaluate import evaluate

    record, curves, _ = run_job(job, splits=("validation",))
    untrained = (
        TrainingRun(
            job.method, job.config(), episodes=job.spec.episodes, seed=job.seed, num_envs=job.spec.num_envs
        )
        .result()
        .policy
    )
    before = evaluate(untrained, None, episodes=job.spec.eval_episodes)
    trained, curve, episodes = record["validation"], curves["processed_mbit"], job.spec.episodes
    return {
        "algo": job.method,
        "seed": job.seed,
        "episodes": episodes,
        "wall_s": record["wall_s"],
        "cpu_s": record["cpu_s"],
        "env_steps_per_s": episodes * ScenarioConfig().num_slots / record["wall_s"],
        "processed_mbit": trained["processed_mbit_mean"],
        "processed_mbit_ci95": trained["processed_mbit_ci95"],
        "violation_rate": trained["violation_rate"],
        "untrained_mbit": before["processed_mbit_mean"],
        "untrained_violation_rate": before["violation_rate"],
        "convergence_change": convergence_change(curve),
        "final_train_mbit": float(np.mean(curve[-CONVERGENCE_WINDOW:])),
        "user_reward": float(np.mean(curves["user_reward"][-CONVERGENCE_WINDOW:])),
        "uav_reward": float(np.mean(curves["uav_reward"][-CONVERGENCE_WINDOW:])),
    }


def _iteration_section(
    lines: list[str], variants: tuple[str, ...], episodes: int, cfg: ScenarioConfig
) -> dict:
    """Section 1: one training iteration of every variant, and what the figures' budget costs at that rate."""
    say(lines, "\n1. one training iteration (rollout of num_envs episodes + update):")
    iteration = {}
    for algo in variants:
        t = time_iterations(algo, cfg)
        iterations = -(-episodes // t["episodes_per_iteration"])
        t["budget_wall_s"] = t["wall_s"] * iterations
        t["budget_cpu_s"] = t["cpu_s"] * iterations
        iteration[algo] = t
        say(
            lines,
            f"  {algo:<18} wall {t['wall_s']:.3f} s (cpu {t['cpu_s']:.3f} s; rollout {t['rollout_s']:.3f}, "
            f"update {t['update_s']:.3f}) -> {episodes} episodes: {t['budget_wall_s']:.0f} s wall, "
            f"{t['budget_cpu_s']:.0f} s cpu",
        )
    ckan = iteration.get("ckan-happo")
    if ckan is not None:
        verdict = "PASS" if ckan["budget_cpu_s"] <= TIME_LIMIT_S else "FAIL"
        say(
            lines,
            f"  CKAN-HAPPO budget run: {ckan['budget_cpu_s']:.0f} CPU-s (bound {TIME_LIMIT_S:.0f} s): "
            f"{verdict}",
        )
    return iteration


def _actor_section(lines: list[str], results: dict, cfg: ScenarioConfig) -> None:
    """Section 2: the actors' training step at the update's batch sizes, then the networks' benchmark."""
    from benchmarks.networks_bench import bench_networks

    say(lines, "\n2. actor training step at the update's batch sizes (fastest of 5, microseconds):")
    actors = time_actor_steps(cfg)
    results["actor_steps"] = actors
    for label, row in actors.items():
        say(
            lines,
            f"  {label}, batch {row['batch']}, obs {row['obs_dim']} -> act {row['act_dim']}: "
            + ", ".join(f"{k} {v:,.0f} us ({row['params'][k]} params)" for k, v in row["us"].items()),
        )
        say(
            lines,
            f"    ckan / cnn {row['ckan_over_cnn']:.2f}x, ckan / parameter-matched MLP head "
            f"{row['ckan_over_matched']:.2f}x",
        )
    say(lines, "  networks benchmark (benchmarks.networks_bench, default ActorConfig, batch 320):")
    nets = bench_networks(verbose=False)
    results["networks_bench"] = {"ratios": nets["ratios"], "heads": nets["heads"], "pass": nets["pass"]}
    for key, ratio in nets["ratios"].items():
        heads = nets["heads"][key]
        names = list(heads)
        say(
            lines,
            f"    {key}: ckan / cnn {ratio['ckan']:.2f}x, cnn-kanmatched / cnn "
            f"{ratio['cnn-kanmatched']:.2f}x; KAN head / matched MLP head "
            f"{heads[names[0]] / heads[names[1]]:.2f}x",
        )


def _env_steps_section(lines: list[str], happo: dict, sb3: dict, steps: int) -> dict:
    """Section 3: environment steps per second of whole training runs, HAPPO's against SB3's."""
    out = {
        "ckan-happo": happo,
        "sb3-ppo": sb3,
        "happo_over_sb3": happo["env_steps_per_s"] / sb3["env_steps_per_s"],
    }
    say(lines, "\n3. environment steps per second of whole training runs:")
    say(lines, f"  CKAN-HAPPO ({happo['episodes']} episodes): {happo['env_steps_per_s']:,.0f} env-steps/s")
    say(
        lines,
        f"  SB3 PPO on CentralizedEnv ({steps} env-steps): {sb3['env_steps_per_s']:,.0f} env-steps/s"
        + (
            f", {sb3['processed_mbit']:.1f} Mbit per episode (violations {sb3['violation_rate']:.3f})"
            if "processed_mbit" in sb3
            else ""
        ),
    )
    say(lines, f"  ratio HAPPO / SB3: {out['happo_over_sb3']:.2f}x")
    return out


def bench_train(
    quick: bool = False,
    report: bool = False,
    jobs: int = 1,
    seeds: int = 3,
    episodes: int | None = None,
    variants: tuple[str, ...] = VARIANTS,
    out: Path | None = DEFAULT_OUT,
    sb3_steps: int | None = None,
) -> dict:
    """Run the benchmark (see the module docstring); print it, write it to ``out`` (JSON + .txt),
    return it."""
    from mcs.agents.happo import HAPPOConfig
    from mcs.agents.train import PAPER_EPISODES

    episodes = PAPER_EPISODES if episodes is None else episodes
    previous_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    lines: list[str] = []
    cfg = ScenarioConfig()
    results: dict = {"budget_episodes": episodes}
    try:
        say(
            lines,
            f"training benchmark: paper scenario (K={cfg.num_users}, U={cfg.num_uavs}, N={cfg.num_slots}), "
            f"1 torch thread, figures' budget {episodes} episodes",
        )
        results["iteration"] = _iteration_section(lines, variants, episodes, cfg)
        _actor_section(lines, results, cfg)
        run_episodes = min(episodes, 10 * HAPPOConfig().num_envs) if quick else episodes
        steps = sb3_steps if sb3_steps is not None else run_episodes * cfg.num_slots
        sb3 = sb3_run(steps, evaluate_policy=not quick)
        happo = None
        if report and not quick:
            results["learning"] = _learning_report(lines, variants, seeds, episodes, jobs, sb3)
            happo = _happo_speed(results["learning"]["runs"], episodes, cfg)
        if happo is None:
            happo = env_steps_per_second("ckan-happo", run_episodes)
        results["env_steps"] = _env_steps_section(lines, happo, sb3, steps)
    finally:
        torch.set_num_threads(previous_threads)
    if out is not None:
        write_report(out, results, lines)
        print(f"\nwritten: {out} and {Path(out).with_suffix('.txt')}")
    return results


def _happo_speed(runs: list[dict], episodes: int, cfg: ScenarioConfig) -> dict | None:
    """CKAN-HAPPO's environment steps per second, the mean over the learning report's runs
    (None without one)."""
    ckan_runs = [r for r in runs if r["algo"] == "ckan-happo"]
    if not ckan_runs:
        return None
    return {
        "episodes": episodes,
        "env_steps": episodes * cfg.num_slots,
        "env_steps_per_s": float(np.mean([r["env_steps_per_s"] for r in ckan_runs])),
        "source": "mean over the learning report's CKAN-HAPPO runs",
    }


def _baselines(sb3: dict) -> dict:
    """The heuristic's, the random policy's and SB3 PPO's processed data and violation rate."""
    from mcs.baselines.heuristic import heuristic_policy
    from mcs.envs.evaluate import RandomPolicy, evaluate

    out = {}
    for name, policy in (("heuristic", heuristic_policy(None)), ("random", RandomPolicy(None, seed=0))):
        score = evaluate(policy, None, episodes=EVAL_EPISODES)
        out[name] = {
            "processed_mbit": score["processed_mbit_mean"],
            "violation_rate": score["violation_rate"],
        }
    return {**out, "sb3-ppo": sb3}


def _variant_summary(rows: list[dict], baselines: dict) -> dict:
    """One variant's mean over its seeds, against the heuristic, and its checks."""
    mbit = np.array([r["processed_mbit"] for r in rows])
    checks = {
        "beats_untrained": all(r["processed_mbit"] > r["untrained_mbit"] for r in rows),
        "beats_random": bool(np.all(mbit > baselines["random"]["processed_mbit"])),
        "violations_below_5pct": all(r["violation_rate"] < 0.05 for r in rows),
        "converged": all(abs(r["convergence_change"]) < CONVERGENCE_TOLERANCE for r in rows),
    }
    return {
        "processed_mbit_mean": float(mbit.mean()),
        "processed_mbit_min": float(mbit.min()),
        "over_heuristic": float(mbit.mean() / baselines["heuristic"]["processed_mbit"]),
        "violation_rate_mean": float(np.mean([r["violation_rate"] for r in rows])),
        **checks,
    }


def _learning_report(lines, variants, seeds, episodes, jobs, sb3) -> dict:
    """Section 4: the learning runs, the baselines, a summary per variant and the best variant."""
    say(
        lines,
        f"\n4. learning report: {len(variants)} variants x {seeds} seeds x {episodes} episodes, "
        f"{jobs} processes; evaluation: {EVAL_EPISODES} held-out episodes, mean actions",
    )
    start = time.perf_counter()
    runs = run_all(learning_run, learning_jobs(variants, seeds, episodes), jobs, fresh_workers=True)
    baselines = _baselines(sb3)
    learning = {"runs": runs, "baselines": baselines, "wall_s": time.perf_counter() - start}
    say(
        lines,
        "  baselines: "
        + ", ".join(
            f"{k} {v['processed_mbit']:.1f} Mbit (violations {v['violation_rate']:.3f})"
            for k, v in baselines.items()
        ),
    )
    say(
        lines,
        f"  {'variant':<18}{'seed':>5}{'Mbit':>9}{'untrained':>10}{'viol.':>7}{'x heur.':>8}"
        f"{'conv.':>8}{'wall s':>8}{'cpu s':>7}",
    )
    for r in runs:
        say(
            lines,
            f"  {r['algo']:<18}{r['seed']:>5}{r['processed_mbit']:>9.1f}{r['untrained_mbit']:>10.1f}"
            f"{r['violation_rate']:>7.3f}"
            f"{r['processed_mbit'] / baselines['heuristic']['processed_mbit']:>8.3f}"
            f"{r['convergence_change']:>+8.3f}{r['wall_s']:>8.0f}{r['cpu_s']:>7.0f}",
        )
    summary = {algo: _variant_summary([r for r in runs if r["algo"] == algo], baselines) for algo in variants}
    learning["summary"] = summary
    say(lines, "  summary (mean over seeds):")
    for algo, s in summary.items():
        flags = ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in s.items() if isinstance(v, bool))
        say(
            lines,
            f"    {algo:<18} {s['processed_mbit_mean']:.1f} Mbit = {s['over_heuristic']:.3f}x heuristic, "
            f"violations {s['violation_rate_mean']:.3f}; {flags}",
        )
    best = max(summary, key=lambda a: summary[a]["processed_mbit_mean"])
    target = summary[best]["processed_mbit_mean"] >= baselines["heuristic"]["processed_mbit"]
    learning["best"] = {"algo": best, "reaches_heuristic": bool(target)}
    say(lines, f"  best variant {best}: {'reaches' if target else 'does NOT reach'} the heuristic")
    return learning


def add_train_parser(subparsers) -> None:
    """Register ``train`` in the ``python -m benchmarks.bench`` parser."""
    parser = subparsers.add_parser("train", help="HAPPO training speed (and, with --report, learning)")
    parser.add_argument(
        "--quick",
        action="store_true",
        help="timing only, with short runs in section 3 (default: whole-budget runs)",
    )
    parser.add_argument("--report", action="store_true", help="add the learning report (long)")
    parser.add_argument("--jobs", type=int, default=1, help="processes for the learning report")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=None, help="budget (default: the figures')")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON file (and .txt beside it)")
    parser.set_defaults(
        func=lambda args: bench_train(
            args.quick, args.report, args.jobs, args.seeds, args.episodes, tuple(args.variants), args.out
        )
    )
