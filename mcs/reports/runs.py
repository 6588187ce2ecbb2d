"""A training run's folder, as ``python -m mcs train --out DIR`` writes it, for a student's own
experiments: load its policy and scenario, evaluate it, compare runs with the baselines on the
same episodes, and draw their learning curves (``python -m mcs evaluate``, ``compare`` and ``plot``;
``python -m mcs render`` draws an episode of a trained policy, :mod:`mcs.envs.render`).

Every comparison here is on common episodes: each policy plays the same held-out episodes (by
default the validation episodes of :data:`mcs.envs.evaluate.EVAL_SEED`, never the book's test episodes),
so the difference of two policies is taken episode by episode (a paired interval over episodes,
:func:`mcs.analysis.stats.paired_contrast`). That interval says how sure the numbers are about *these*
trained policies on such episodes; whether another training seed would do the same needs more
runs (chapter 9, "Statistics over seeds").
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mcs.agents.policy import load_policy
from mcs.analysis.stats import mean_ci95, paired_contrast
from mcs.baselines.heuristic import heuristic_policy
from mcs.core.atomic import write_atomic
from mcs.envs.evaluate import EVAL_SEED, RandomPolicy, evaluate, scenario_for
from mcs.reports.plotting import moving_average
from mcs.reports.table import Table, interval_to_its_precision

DETERMINISTIC_NOTE = (
    "the trained policy acts with its mean action (no exploration noise) on held-out "
    "episodes; the training curve is the exploring policy on its training episodes, so "
    "the two can differ, most after a short run"
)


def policy_file(path: Path | str) -> Path:
    """``path`` itself if it is a file, else the ``policy.pt`` of the run folder ``path``."""
    path = Path(path)
    if path.is_dir():
        path = path / "policy.pt"
    if not path.is_file():
        raise ValueError(
            f"no trained policy at {path} (train to the end first: python -m mcs train --out DIR)"
        )
    return path


def load_run(path: Path | str):
    """The trained policy of a run folder or a ``policy.pt`` file (:func:`mcs.load_policy
    <mcs.agents.policy.load_policy>`)."""
    return load_policy(policy_file(path))


def run_label(path: Path | str) -> str:
    """A run's name in tables: its folder's name, with the algorithm and seed when config.json says them."""
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    config = folder / "config.json"
    if config.is_file():
        meta = json.loads(config.read_text())
        return f"{folder.name} ({meta.get('algo', '?')}, seed {meta.get('seed', '?')})"
    return folder.name


def compare(
    paths: list,
    heuristic: bool = True,
    random: bool = True,
    episodes: int = 32,
    seed: int = EVAL_SEED,
    overrides: dict | None = None,
) -> Table:
    """Every run of ``paths`` (folders or policy files) and the chosen baselines on the same episodes of
    the first run's scenario (with ``overrides``): processed data and paper objective per episode with
    95% intervals over the episodes, the violation rate, and each run's paired difference from the
    heuristic (when it is shown), each interval to its own precision
    (:func:`mcs.reports.table.interval_to_its_precision`)."""
    if not paths:
        raise ValueError("compare needs at least one run")
    policies = {}
    for path in paths:
        name = run_label(path)
        if name in policies:  # the same run named twice: keep both rows apart
            name = f"{name} #{sum(key.startswith(name) for key in policies) + 1}"
        policies[name] = load_run(path)
    cfg = scenario_for(next(iter(policies.values())), None, overrides)
    if heuristic:
        policies["heuristic"] = heuristic_policy(cfg)
    if random:
        policies["random"] = RandomPolicy(cfg, seed=0)
    scores = {name: evaluate(policy, cfg, episodes=episodes, seed=seed) for name, policy in policies.items()}
    rows = []
    for name, score in scores.items():
        processed = score["processed_mbit_episodes"]
        difference = "-"
        if heuristic and name != "heuristic":
            pair = paired_contrast(processed, scores["heuristic"]["processed_mbit_episodes"])
            difference = interval_to_its_precision(pair.mean, pair.half_width)
        mean, half = mean_ci95(processed)
        objective, objective_half = mean_ci95(score["objective_mbit_episodes"])
        rows.append(
            (
                name,
                interval_to_its_precision(float(mean), float(half)),
                interval_to_its_precision(float(objective), float(objective_half)),
                f"{score['violation_rate']:.3f}",
                difference,
            )
        )
    return Table(
        ("policy", "processed (Mbit)", "objective (Mbit)", "violations", "- heuristic (Mbit)"),
        rows,
        title=f"{episodes} episodes from seed {seed}, K={cfg.num_users}, U={cfg.num_uavs}",
        notes=(
            "intervals: 95% over the episodes; the difference is paired episode by episode",
            DETERMINISTIC_NOTE,
        ),
        align="lrrrr",
    )


def run_curves(path: Path | str) -> dict:
    """The per-episode curves of a run folder (``curves.json``), as arrays."""
    path = Path(path)
    file = (path if path.is_dir() else path.parent) / "curves.json"
    if not file.is_file():
        raise ValueError(f"no curves.json in {file.parent} (a run folder of python -m mcs train)")
    return {key: np.asarray(values) for key, values in json.loads(file.read_text())["curves"].items()}


def plot_runs(paths: list, out: Path | str, key: str = "processed_mbit", window: int = 50) -> None:
    """The learning curves (``key``, moving average over ``window`` episodes) of every run of ``paths``
    in one figure, written atomically to the ``.png`` file ``out``."""

    if not paths:
        raise ValueError("plot needs at least one run")
    if Path(out).suffix != ".png":
        raise ValueError(f"out must end in .png, got {Path(out).name!r}")
    fig = Figure(figsize=(7, 4), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for path in paths:
        curves = run_curves(path)
        if key not in curves:
            raise ValueError(f"key must be one of {sorted(curves)}, got {key!r}")
        curve = curves[key]
        smooth = moving_average(curve, min(window, len(curve)))
        ax.plot(np.arange(1, len(smooth) + 1), smooth, label=run_label(path))
    ax.set_xlabel("training episode")
    ax.set_ylabel(f"{key} ({window}-episode moving average)")
    ax.set_title("training curves (the exploring policy on its training episodes)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    write_atomic(out, lambda handle: fig.savefig(handle, format="png"), binary=True)
