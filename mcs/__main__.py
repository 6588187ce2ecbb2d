"""The command line ``python -m mcs``: training runs, their evaluation, comparison, curves and drawings,
and the book's experiments.

``python -m mcs train --algo ckan-happo --episodes N --seed S --out DIR``, then
``python -m mcs evaluate DIR``, ``python -m mcs compare DIR ... --heuristic --random``,
``python -m mcs plot DIR ... --out curves.png`` and ``python -m mcs render DIR --out episode.gif``
(:mod:`mcs.reports.runs`, :mod:`mcs.envs.render`); ``python -m mcs reproduce ...``, the experiments of
:mod:`mcs.experiments`, and ``python -m mcs rerun RESULT.json``, one of their jobs again, compared with its
file.

``train`` writes into ``DIR``:

- ``config.json``: the run (algorithm, seed, HAPPO configuration, scenario) and the episode budget;
- ``curves.json``: the per-episode curves so far (rewrites are atomic: temporary file + ``os.replace``);
- ``checkpoint.pt``: everything needed to continue exactly (weights, optimiser states, normalisation
  statistics, the generators of numpy, torch and the environments, the iteration and the curves; named
  tensors only, read with ``torch.load(weights_only=True)``), written every ``--checkpoint-every``
  iterations, at the end and on Ctrl-C (after the iteration in progress; a second Ctrl-C stops at once);
- ``policy.pt``: the trained policy at the end (``mcs.agents.policy.load_policy``).

At the end ``train`` prints the trained policy's evaluation beside the heuristic's and random's
(``--no-summary`` skips it).

Run again with the same ``DIR`` and it resumes from ``checkpoint.pt`` (a larger ``--episodes`` trains
on); the result equals that of an uninterrupted run. The rules are those of the experiment runner
(:mod:`mcs.agents.resume`): a checkpoint that is damaged, not one, or written by an earlier version of mcs is
moved aside to ``checkpoint.pt.invalid`` with a line that says so, and training starts from the
beginning; one of another run (other settings, or more episodes than asked for) is refused with the
file and each setting that differs, and left as it is. ``--restart`` ignores any checkpoint: it starts
over and keeps the earlier run's files in ``DIR/set-aside-N``. ``--set key=value`` overrides a
:class:`~mcs.agents.happo.config.HAPPOConfig` or :class:`~mcs.model.config.ScenarioConfig` field (value parsed
as JSON, else taken as a string; ``happo.`` / ``scenario.`` prefixes say which, and a name that both
configurations had would be refused without one: they share none); one setting of an
agent type is ``happo.per_type.<type>.<setting>``, e.g. ``--set happo.per_type.uav.gamma=0.8``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import torch
from tqdm.auto import tqdm

from mcs.agents.happo import HAPPOConfig
from mcs.agents.resume import resume, train_with_checkpoints
from mcs.agents.train import ALGORITHMS, PAPER_EPISODES, TrainingRun
from mcs.core.atomic import write_json_atomic
from mcs.core.kernels import describe, kernel_difference, level_changes_kernels
from mcs.core.machine import FORCED_ENVIRONMENTS
from mcs.envs.evaluate import scenario_for
from mcs.envs.render import episode_trace, save_trajectories
from mcs.experiments import (
    add_reproduce_arguments,
    add_rerun_arguments,
    cmd_reproduce,
    cmd_rerun,
    machine_info,
)
from mcs.experiments.overrides import parse_overrides, parse_scenario
from mcs.model.config import ScenarioConfig
from mcs.reports.runs import compare, load_run, plot_runs

PRESETS = {"default": HAPPOConfig, "harl": HAPPOConfig.harl, "paper": HAPPOConfig.paper}


RUN_FILES = ("checkpoint.pt", "config.json", "curves.json", "policy.pt")  # what a training folder holds


def set_aside(out: Path) -> Path | None:
    """Move the files of an earlier run in ``out`` into a new subfolder ``set-aside-N``; returns it (None
    when there was nothing to move)."""
    present = [out / name for name in RUN_FILES if (out / name).exists()]
    if not present:
        return None
    n = 1
    while (out / f"set-aside-{n}").exists():
        n += 1
    folder = out / f"set-aside-{n}"
    folder.mkdir()
    for path in present:
        os.replace(path, folder / path.name)
    return folder


def write_outputs(out: Path, run) -> None:
    curves = {name: values.tolist() for name, values in run.curves().items()}
    write_json_atomic(
        out / "curves.json",
        {
            "iteration": run.iteration,
            "episodes": len(curves["user_reward"]),
            "wall_s": run.wall_s,
            "curves": curves,
        },
    )


def cmd_train(args) -> int:

    happo_overrides, scenario_overrides = parse_overrides(args.set or [])
    torch.set_num_threads(args.threads)
    scenario = ScenarioConfig(**scenario_overrides)
    run = TrainingRun(
        args.algo,
        scenario,
        args.episodes,
        args.seed,
        args.num_envs,
        config=PRESETS[args.preset](),
        **happo_overrides,
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    checkpoint = out / "checkpoint.pt"
    if args.restart and (kept := set_aside(out)) is not None:
        print(f"starting {out} over; the earlier run's files are in {kept}", file=sys.stderr)
    if resume(run, checkpoint) is not None:
        print(f"resuming {out} from iteration {run.iteration}", file=sys.stderr)
    write_json_atomic(
        out / "config.json", {**run.describe(), "episodes": args.episodes, "preset": args.preset}
    )
    bar = tqdm(
        total=run.total_iterations, initial=run.iteration, desc=args.algo, unit="it", disable=args.no_progress
    )

    def stepped(run) -> None:
        bar.update()
        bar.set_postfix(mbit=f"{run.trainer.curves['processed_mbit'][-1]:.0f}")

    try:
        train_with_checkpoints(
            run,
            checkpoint,
            every_iterations=args.checkpoint_every,
            save_at_end=True,
            after_step=stepped,
            after_save=lambda run: write_outputs(out, run),
        )
    except KeyboardInterrupt:
        bar.close()
        print(f"interrupted at iteration {run.iteration}; rerun the same command to resume", file=sys.stderr)
        return 130
    bar.close()
    run.result().policy.save(out / "policy.pt")
    if not args.no_summary:
        print(compare([out], episodes=args.eval_episodes))
    return 0


def cmd_evaluate(args) -> int:
    print(
        compare(
            [args.run],
            heuristic=False,
            random=False,
            episodes=args.episodes,
            seed=args.seed,
            overrides=parse_scenario(args.scenario or []),
        )
    )
    return 0


def cmd_plot(args) -> int:
    plot_runs(args.runs, args.out, key=args.key, window=args.window)
    print(f"wrote {args.out}")
    return 0


def cmd_render(args) -> int:
    policy = load_run(args.run)
    trace = episode_trace(
        policy, scenario_for(policy, None, parse_scenario(args.scenario or [])), seed=args.seed
    )
    save_trajectories(trace, args.out)
    print(
        f"wrote {args.out}: {trace['processed_mbit'].sum():.1f} Mbit processed "
        f"in the episode of seed {args.seed}"
    )
    return 0


def cmd_compare(args) -> int:
    print(
        compare(
            args.runs,
            heuristic=args.heuristic,
            random=args.random,
            episodes=args.episodes,
            seed=args.seed,
            overrides=parse_scenario(args.scenario or []),
        )
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m mcs", description="CKAN-HAPPO for UAV-assisted crowdsensing"
    )
    commands = parser.add_subparsers(dest="command", required=True)
    train = commands.add_parser(
        "train",
        help="train a HAPPO variant (resumable)",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    train.add_argument("--algo", choices=sorted(ALGORITHMS), default="ckan-happo", help="the HAPPO variant")
    train.add_argument("--episodes", type=int, default=PAPER_EPISODES, help="training episodes in all")
    train.add_argument("--seed", type=int, default=0, help="the training seed")
    train.add_argument("--out", required=True, help="output directory (rerun with the same one to resume)")
    train.add_argument(
        "--num-envs",
        type=int,
        default=None,
        help="lockstep environments per rollout (None: the HAPPOConfig's)",
    )
    train.add_argument("--preset", choices=sorted(PRESETS), default="default", help="base HAPPOConfig")
    train.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="override a config field (repeatable)"
    )
    train.add_argument("--checkpoint-every", type=int, default=10, help="iterations between checkpoints")
    train.add_argument("--threads", type=int, default=1, help="torch threads")
    train.add_argument("--no-progress", action="store_true", help="no tqdm bar")
    train.add_argument(
        "--eval-episodes",
        type=int,
        default=32,
        help="episodes of the closing comparison with the heuristic and random",
    )
    train.add_argument("--no-summary", action="store_true", help="skip the closing comparison")
    train.add_argument(
        "--restart",
        action="store_true",
        help="start over: move the folder's earlier run (checkpoint, curves, policy) into set-aside-N",
    )
    train.set_defaults(func=cmd_train)
    for name, helptext in (
        ("evaluate", "evaluate one trained run (or policy.pt) on held-out episodes"),
        ("compare", "compare trained runs with each other and the baselines on the same episodes"),
    ):
        sub = commands.add_parser(name, help=helptext, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
        if name == "evaluate":
            sub.add_argument("run", help="a run folder of python -m mcs train, or its policy.pt")
        else:
            sub.add_argument("runs", nargs="+", help="run folders or policy.pt files")
            sub.add_argument("--heuristic", action="store_true", help="add the heuristic baseline")
            sub.add_argument("--random", action="store_true", help="add the random policy")
        sub.add_argument("--episodes", type=int, default=32, help="held-out episodes")
        sub.add_argument("--seed", type=int, default=10_000, help="first episode seed (validation episodes)")
        sub.add_argument(
            "--scenario",
            action="append",
            metavar="KEY=VALUE",
            help="change a ScenarioConfig field of the run's own scenario (repeatable)",
        )
        sub.set_defaults(func=cmd_evaluate if name == "evaluate" else cmd_compare)
    plot = commands.add_parser(
        "plot",
        help="draw the learning curves of one or more runs",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    plot.add_argument("runs", nargs="+", help="run folders of python -m mcs train")
    plot.add_argument("--out", required=True, help="the .png file to write")
    plot.add_argument(
        "--key",
        default="processed_mbit",
        help="curve: processed_mbit, objective_mbit, user_reward, uav_reward or violation_rate",
    )
    plot.add_argument("--window", type=int, default=50, help="moving-average window (episodes)")
    plot.set_defaults(func=cmd_plot)
    render = commands.add_parser(
        "render",
        help="draw one episode of a trained policy (.png, or .gif per slot)",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    render.add_argument("run", help="a run folder of python -m mcs train, or its policy.pt")
    render.add_argument("--out", required=True, help="the .png or .gif file to write")
    render.add_argument("--seed", type=int, default=10_000, help="the episode's seed (validation episodes)")
    render.add_argument(
        "--scenario",
        action="append",
        metavar="KEY=VALUE",
        help="change a ScenarioConfig field of the run's own scenario (repeatable)",
    )
    render.set_defaults(func=cmd_render)
    _add_reproduce_parser(commands)
    _add_rerun_parser(commands)
    _add_kernels_parser(commands)
    return parser


def _add_reproduce_parser(commands) -> None:
    """``reproduce``: the paper's experiments as resumable jobs (:mod:`mcs.experiments`)."""
    parser = commands.add_parser("reproduce", help="run the figures' experiments (resumable)")
    add_reproduce_arguments(parser)
    parser.set_defaults(func=cmd_reproduce)


def _add_rerun_parser(commands) -> None:
    """``rerun``: one committed job again from its result file, compared with it."""
    parser = commands.add_parser("rerun", help="rerun the job of one result file and compare its evaluation")
    add_rerun_arguments(parser)
    parser.set_defaults(func=cmd_rerun)


def _add_kernels_parser(commands) -> None:
    """``kernels``: what decides the kernels here, what differs from a record's, how to force lower ones."""
    parser = commands.add_parser(
        "kernels", help="which kernels torch and NumPy run here (book: Reproducing the book)"
    )
    parser.add_argument(
        "--record",
        type=Path,
        default=None,
        help="a result file or benchmark report: say what differs between its kernels and these",
    )
    parser.add_argument(
        "--force",
        choices=sorted(FORCED_ENVIRONMENTS),
        default=None,
        help="print the variables that force this lower level, as NAME=value words for env",
    )
    parser.add_argument(
        "--only-if-other",
        action="store_true",
        help="with --force: print nothing when the level runs the kernels this process runs",
    )
    parser.set_defaults(func=cmd_kernels)


def cmd_kernels(args) -> int:
    """Print this process's kernels, the difference from a record's, or a level's forcing variables."""
    if args.force is not None:
        if not args.only_if_other or level_changes_kernels(args.force):
            print(" ".join(f"{name}={value}" for name, value in FORCED_ENVIRONMENTS[args.force].items()))
        return 0

    torch.set_num_threads(1)  # as the records were made
    here = machine_info()
    print("\n".join(describe(here["kernels"])))
    if args.record is not None:
        try:
            recorded = json.loads(args.record.read_text())["machine"]
        except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
            raise ValueError(
                f"record must be a result file or report with a machine entry: {args.record} "
                f"({type(exc).__name__}: {exc})"
            ) from exc
        difference = kernel_difference(recorded, here)
        print(
            f"against {args.record.name}: "
            f"{difference or 'the same kernels: its numbers reproduce bitwise here'}"
        )
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a read-only or full folder (mcs.core.atomic names it)
        print(f"error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
