"""The trainer before and after its speed work, side by side in one run: ``python -m benchmarks.bench speed``.

The code of the commit before the speed work (:data:`BASELINE`, or ``--old COMMIT``) and of the new
commit (``--new``, ``HEAD`` by default) are unpacked with ``git archive`` into a temporary folder, and
every measurement runs once on each, in a fresh process on one thread (``benchmarks/speed_worker.py``),
old and new in turn (the order swapped every other repeat, so a drift of the machine falls on both).
Parts:

- ``train``: one HAPPO run on the crowdsensing network at the figures' budget (8000 episodes) for
  CKAN, CNN and MLP actors: wall seconds, the median of ``--repeats`` runs each;
- ``mpe``: seconds per iteration of HAPPO on PettingZoo MPE ``simple_spread_v3`` at HARL's preset
  (the ``mpe2`` package, continuous actions, 20 environments, MLP 128 x 128, one thread);
- ``learn``: the same trained to 0.86 M environment-steps for each of ``--seeds``, on both trees: the
  team reward at 0.44 M and 0.86 M steps (the learning must be no worse);
- ``machine``: how close an update comes to the machine (``benchmarks.machine``) on both trees;
- ``levers``: on the new tree, one forward and backward pass of the CKAN users' actor at the update's
  batch without and with the allocator's setting (:mod:`mcs.core.allocator`), and under
  ``torch.compile``, which the trainer does not use (the report says why).

Each measurement is written, as it finishes, to its own JSON file in ``--runs`` (atomically), and a
measurement whose file exists is not made again: an interrupted benchmark resumes where it stopped,
and two processes may share the work when they are given different ``--parts`` or ``--seeds``. The
report (``--out``, JSON and ``.txt``) is assembled from every file of the folder.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from mcs.core.atomic import write_json_atomic

REPO = Path(__file__).resolve().parent.parent
WORKER = Path(__file__).resolve().parent / "speed_worker.py"
#: The last commit before the speed work: the old side of every ratio.
BASELINE = "b545a7a"
PARTS = ("train", "mpe", "learn", "machine", "levers")
#: The levers measured alone (name -> the worker's actor_pass arguments), on the new side.
LEVERS = {
    "eager, freed memory returned": {"keep_memory": False, "compiled": False},
    "eager, freed memory kept": {"keep_memory": True, "compiled": False},
    "torch.compile, freed memory kept": {"keep_memory": True, "compiled": True},
}
TRAIN_ALGOS = ("ckan-happo", "cnn-happo", "mlp-happo")
TRAIN_EPISODES = 8000
MPE_ITERATIONS, MPE_WARMUP = 40, 3
LEARN_STEPS = 860_000
LEARN_MARKS = (440_000, 860_000)
DEFAULT_OUT = REPO / "book" / "results" / "bench_speed.json"
SIDES = ("old", "new")


def unpack(commit: str, into: Path) -> Path:
    """The files of ``commit`` (``git archive``) under ``into``; returns the folder."""
    into.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(["git", "-C", str(REPO), "archive", commit], capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive.stdout, check=True)
    return into


def resolve(commit: str) -> str:
    return subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", commit], capture_output=True, text=True, check=True
    ).stdout.strip()


def measure(tree: Path, task: str, args: dict) -> dict:
    """One measurement by the worker on ``tree`` (one thread); its JSON answer."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONHASHSEED": "0"}
    done = subprocess.run(
        [sys.executable, str(WORKER), str(tree), task, json.dumps(args)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tree,
    )
    if done.returncode != 0:
        raise RuntimeError(f"{task} {args} on {tree} failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def plan(parts, repeats: int, seeds, episodes: int) -> list[tuple[str, str, dict, str]]:
    """(file name, task, arguments, side) of every measurement, in the order they run."""
    todo = []
    for repeat in range(repeats):
        sides = SIDES if repeat % 2 == 0 else SIDES[::-1]
        if "train" in parts:
            for algo in TRAIN_ALGOS:
                args = {"algo": algo, "episodes": episodes, "seed": 0}
                todo += [(f"train-{algo}-{episodes}-r{repeat}-{s}", "train", args, s) for s in sides]
        if "mpe" in parts:
            args = {"iterations": MPE_ITERATIONS, "warmup": MPE_WARMUP, "seed": 0}
            todo += [(f"mpe-r{repeat}-{s}", "mpe_time", args, s) for s in sides]
    if "machine" in parts:
        todo += [(f"machine-{s}", "machine", {"algos": list(TRAIN_ALGOS)}, s) for s in SIDES]
    if "levers" in parts:
        for number, args in enumerate(LEVERS.values()):
            todo.append((f"levers-{number}-new", "actor_pass", args, "new"))
    if "learn" in parts:
        for seed in seeds:
            args = {"steps": LEARN_STEPS, "marks": list(LEARN_MARKS), "seed": seed}
            todo += [(f"learn-s{seed}-{s}", "mpe_learn", args, s) for s in SIDES]
    return todo


def run_all(parts, repeats: int, seeds, episodes: int, runs: Path, commits: dict[str, str]) -> None:
    """Make every measurement of :func:`plan` that ``runs`` does not hold yet, on the trees of
    ``commits`` (side -> full commit)."""
    runs.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="mcs-speed-") as tmp:
        trees = {side: unpack(commit, Path(tmp) / side) for side, commit in commits.items()}
        for name, task, args, side in plan(parts, repeats, seeds, episodes):
            path = runs / f"{name}.json"
            if path.exists():
                continue
            print(f"{name} ...", flush=True)
            result = measure(trees[side], task, args)
            write_json_atomic(
                path,
                {
                    "side": side,
                    "commit": commits[side],
                    "task": task,
                    "args": args,
                    "result": result,
                },
            )


def _median(values) -> float:
    return float(statistics.median(values))


def assemble(runs: Path) -> tuple[dict, list[str]]:
    """The report from every measurement in ``runs``: its data and the lines it prints."""
    found = [json.loads(p.read_text()) | {"name": p.stem} for p in sorted(runs.glob("*.json"))]
    lines, data = [], {"train": {}, "mpe": None, "learn": {}, "machine": {}}
    train = [r for r in found if r["task"] == "train"]
    if train:
        lines.append("One HAPPO run at the figures' budget on one thread (wall seconds, median of the runs):")
        lines.append(f"  {'actor':<12}{'old':>9}{'new':>9}{'old/new':>9}   runs")
        learned_lines = []
        for algo in TRAIN_ALGOS:
            walls = {
                s: [r["result"]["wall_s"] for r in train if r["args"]["algo"] == algo and r["side"] == s]
                for s in SIDES
            }
            if not all(walls.values()):
                continue
            old_s, new_s = _median(walls["old"]), _median(walls["new"])
            learned = {  # the processed data of the run's last tenth of episodes (one seed, so one value)
                s: sorted(
                    {
                        r["result"]["last_tenth_processed_mbit"]
                        for r in train
                        if r["args"]["algo"] == algo and r["side"] == s
                    }
                )
                for s in SIDES
            }
            data["train"][algo] = {
                "old_s": old_s,
                "new_s": new_s,
                "ratio": old_s / new_s,
                "runs": walls,
                "last_tenth_mbit": learned,
            }
            lines.append(
                f"  {algo:<12}{old_s:>9.1f}{new_s:>9.1f}{old_s / new_s:>8.2f}x   "
                f"{len(walls['old'])} + {len(walls['new'])}"
            )
            learned_lines.append(
                f"  {algo:<12} old {', '.join(f'{v:.2f}' for v in learned['old'])}, "
                f"new {', '.join(f'{v:.2f}' for v in learned['new'])}"
            )
        lines.append("Processed Mbit per episode over each run's last 800 training episodes (seed 0):")
        lines += learned_lines
    mpe = [r for r in found if r["task"] == "mpe_time"]
    if mpe:
        per = {s: [r["result"] for r in mpe if r["side"] == s] for s in SIDES}
        if all(per.values()):
            row = {
                s: {
                    k: _median(x[k] for x in per[s])
                    for k in ("s_per_iteration", "env_steps_per_s", "rollout_s", "update_s", "env_step_s")
                }
                for s in SIDES
            }
            ratio = row["old"]["s_per_iteration"] / row["new"]["s_per_iteration"]
            data["mpe"] = {**row, "ratio": ratio, "runs": len(per["old"])}
            lines.append(
                "HAPPO on MPE simple_spread_v3 at HARL's preset (seconds per iteration of 500 steps):"
            )
            for s in SIDES:
                r = row[s]
                lines.append(
                    f"  {s:<4} {r['s_per_iteration']:.3f} s ({r['env_steps_per_s']:,.0f} env-steps/s; "
                    f"rollout {r['rollout_s']:.3f} s, of it the environments' step {r['env_step_s']:.3f} s; "
                    f"update {r['update_s']:.3f} s)"
                )
            lines.append(f"  old/new {ratio:.2f}x")
    learn = [r for r in found if r["task"] == "mpe_learn"]
    if learn:
        lines.append(
            "Team reward on MPE at equal steps (the sum over the 3 agents of their episode returns, "
            "mean of the last 200 episodes):"
        )
        for mark in (str(m) for m in LEARN_MARKS):
            per = {
                s: {r["args"]["seed"]: r["result"]["team_reward_at"][mark] for r in learn if r["side"] == s}
                for s in SIDES
            }
            seeds = sorted(set(per["old"]) & set(per["new"]))
            if not seeds:
                continue
            differences = [per["new"][s] - per["old"][s] for s in seeds]
            data["learn"][mark] = {"old": per["old"], "new": per["new"], "seeds": seeds}
            lines.append(
                f"  {int(mark) / 1e6:.2f} M steps: old {statistics.mean(per['old'][s] for s in seeds):.2f}, "
                f"new {statistics.mean(per['new'][s] for s in seeds):.2f} over seeds {seeds}; "
                f"new - old per seed {', '.join(f'{d:+.2f}' for d in differences)}"
            )
    machine = {r["side"]: r["result"] for r in found if r["task"] == "machine"}
    if set(machine) == set(SIDES):
        data["machine"] = machine
        lines.append(
            "How close an update comes to the machine (one thread; share of the update's time, "
            "GFLOP/s counted by the profiler, % of the float32 peak):"
        )
        for side in SIDES:
            lines.append(f"  {side}: peak {machine[side]['peak_gflop_per_s']:.1f} GFLOP/s")
            for row in machine[side]["rows"]:
                parts = ", ".join(
                    f"{part} {100 * p['share']:.0f}% {p['gflop_per_s']:.1f} "
                    f"({100 * p['gflop_per_s'] / machine[side]['peak_gflop_per_s']:.0f}%)"
                    for part, p in row["parts"].items()
                )
                lines.append(f"    {row['algo']:<11} update {row['update_s']:.3f} s: {parts}")
        for side in SIDES:
            for algo, operations in machine[side].get("top_operations", {}).items():
                shown = ", ".join(f"{op['name']} {100 * op['share']:.0f}%" for op in operations[:6])
                lines.append(f"  {side} {algo}, the update's own CPU time by operation: {shown}")
    levers = {r["name"]: r for r in found if r["task"] == "actor_pass"}
    if levers:
        data["levers"] = {}
        lines.append(
            "The CKAN users' actor, one forward and backward pass at the update's batch (new side, seconds):"
        )
        for number, (label, args) in enumerate(LEVERS.items()):
            run = levers.get(f"levers-{number}-new")
            if run is None:
                continue
            result = run["result"]
            data["levers"][label] = {**args, **result}
            lines.append(f"  {label:<34} {result['pass_s']:.4f} (first pass {result['first_pass_s']:.2f})")
    return data, lines


def bench_speed(
    parts=PARTS,
    repeats: int = 3,
    seeds=(0, 1, 2),
    episodes: int = TRAIN_EPISODES,
    runs: Path | None = None,
    out: Path | None = DEFAULT_OUT,
    old: str = BASELINE,
    new: str = "HEAD",
) -> dict:
    """Make the measurements still missing from ``runs``, then print and write the report."""
    from mcs.experiments import write_report

    out = DEFAULT_OUT if out is None else Path(out)
    runs = out.with_name(out.stem + "_runs") if runs is None else Path(runs)
    commits = {"old": resolve(old), "new": resolve(new)}
    run_all(parts, repeats, seeds, episodes, runs, commits)
    data, lines = assemble(runs)
    print("\n".join(lines))
    write_report(
        out,
        {
            "commits": commits,
            "settings": {"repeats": repeats, "episodes": episodes, "learn_seeds": list(seeds)},
            **data,
        },
        lines,
    )
    return data


def add_speed_parser(subparsers) -> None:
    parser = subparsers.add_parser("speed", help="the trainer before and after its speed work, side by side")
    parser.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS))
    parser.add_argument("--repeats", type=int, default=3, help="runs of each timing, per side")
    parser.add_argument(
        "--seeds", type=int, nargs="+", default=[0, 1, 2], help="seeds of the MPE learning runs"
    )
    parser.add_argument("--episodes", type=int, default=TRAIN_EPISODES, help="episodes of each training run")
    parser.add_argument("--old", default=BASELINE, help="the commit on the old side")
    parser.add_argument("--new", default="HEAD", help="the commit on the new side")
    parser.add_argument("--runs", type=Path, default=None, help="folder of the measurements (resumable)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON report (and .txt beside it)")
    parser.set_defaults(
        func=lambda a: bench_speed(
            tuple(a.parts), a.repeats, tuple(a.seeds), a.episodes, a.runs, a.out, a.old, a.new
        )
    )
