"""How close the trainer comes to the machine: ``python -m benchmarks.bench machine``.

For each actor kind of the figures (CKAN, CNN, MLP), at the figures' budget (32 environments, one
torch thread, after two warm-up iterations), one :meth:`~mcs.agents.happo.HAPPOTrainer.update` is
profiled with ``torch.profiler`` (``with_flops=True``) and split into its parts: the actors (every
block's clipped-surrogate epochs), the critics, and the rest (advantages, normalisation, the actors'
refresh). Per part: its seconds, the floating-point work the profiler counts (matrix products and
element-wise arithmetic, whatever ops torch gives a count; what it leaves out makes a rate a lower
bound) and that work per second, against the machine's float32 peak on one core, measured in
the same run (a 2048 x 2048 matrix product). Where the ratio is small, overhead is the target; where it
is large, only less work helps.
"""

from __future__ import annotations

import time
from collections import defaultdict
from pathlib import Path

import torch
from torch.profiler import ProfilerActivity, profile, record_function

from mcs.agents.happo import HAPPOTrainer
from mcs.agents.train import PAPER_EPISODES, TrainingRun

KINDS = ("ckan-happo", "cnn-happo", "mlp-happo")
PARTS = ("actors", "critics", "rest")
PEAK_SIZE = 2048


def machine_peak(size: int = PEAK_SIZE, repeats: int = 5) -> float:
    """The float32 matrix-product rate of one torch thread, in FLOP/s (the best of ``repeats``)."""
    a, b = torch.randn(size, size), torch.randn(size, size)
    a @ b  # warm-up
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - start)
    return 2.0 * size**3 / best


def _labelled(method, label: str):
    def wrapped(*args, **kwargs):
        with record_function(label):
            return method(*args, **kwargs)

    return wrapped


def _part_of(event) -> str:
    """The part an event of the profile belongs to: the label of its nearest labelled ancestor."""
    while event is not None:
        if event.name in ("actors", "critics"):
            return event.name
        event = event.cpu_parent
    return "rest"


def profile_update(algo: str, num_envs: int = 32, seed: int = 0) -> dict:
    """Seconds, counted FLOPs and FLOP/s of each part of one update of ``algo`` (module docstring)."""
    torch.set_num_threads(1)
    run = TrainingRun(algo, episodes=PAPER_EPISODES, seed=seed, num_envs=num_envs)
    trainer = run.trainer
    for _ in range(2):
        trainer.train_iteration()
    trainer.collect()
    originals = {"_update_block": HAPPOTrainer._update_block, "_update_critic": HAPPOTrainer._update_critic}
    trainer._update_block = _labelled(trainer._update_block, "actors")
    trainer._update_critic = _labelled(trainer._update_critic, "critics")
    try:
        start = time.perf_counter()
        with profile(activities=[ProfilerActivity.CPU], with_flops=True) as prof:
            trainer.update()
        wall = time.perf_counter() - start
    finally:
        for name in originals:
            delattr(trainer, name)
    seconds, flops = defaultdict(float), defaultdict(float)
    for event in prof.events():
        part = _part_of(event)
        seconds[part] += event.self_cpu_time_total / 1e6
        flops[part] += event.flops or 0
    total = sum(seconds.values())
    return {
        "algo": algo,
        "update_s": wall,
        "parts": {
            part: {
                "share": seconds[part] / total,
                "seconds": seconds[part],
                "gflop": flops[part] / 1e9,
                "gflop_per_s": flops[part] / 1e9 / max(seconds[part], 1e-12),
            }
            for part in PARTS
        },
    }


def bench_machine(kinds=KINDS, out: Path | None = None) -> dict:
    """Print and return the rates of each part of an update against the machine's peak, and write the
    report to ``out`` (JSON + .txt) when given."""
    from mcs.experiments import write_report

    torch.set_num_threads(1)  # the peak of the one thread every job trains on
    peak = machine_peak() / 1e9
    lines = [f"float32 matrix-product peak of one torch thread: {peak:.1f} GFLOP/s"]
    print(lines[0])
    rows = []
    for algo in kinds:
        row = profile_update(algo)
        rows.append(row)
        lines.append(f"{algo}: one update {row['update_s']:.3f} s (profiled)")
        for part in PARTS:
            p = row["parts"][part]
            lines.append(
                f"  {part:<8} {100 * p['share']:5.1f}% of the time, {p['gflop']:7.3f} GFLOP counted, "
                f"{p['gflop_per_s']:6.1f} GFLOP/s = {100 * p['gflop_per_s'] / peak:5.1f}% of the peak"
            )
        print("\n".join(lines[-1 - len(PARTS) :]))
    report = {"peak_gflop_per_s": peak, "rows": rows}
    if out is not None:
        write_report(out, report, lines)
    return report


def add_machine_parser(subparsers) -> None:
    parser = subparsers.add_parser("machine", help="an update's work per second against the machine's peak")
    parser.add_argument("--only", nargs="+", choices=KINDS, default=list(KINDS))
    parser.add_argument("--out", type=Path, default=None, help="JSON report (and .txt beside it)")
    parser.set_defaults(func=lambda args: bench_machine(tuple(args.only), args.out))
