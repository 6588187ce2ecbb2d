"""The paper's Fig. 3-6, the book's other results figures and the statistics behind them, drawn from
result files (``mcs.experiments``), with the selection of records and the names of the metrics that
the tables share (:func:`~mcs.reports.plotting.select_records`, :func:`~mcs.reports.plotting.job_status`,
:data:`~mcs.reports.plotting.METRIC_NAMES`).

Every learned curve and point is the mean over seeds with a 95% confidence interval from the
t-distribution (book: Modelling decisions, 'Figures and intervals'). Nothing here trains or
evaluates: it only reads records. The tables are in :mod:`mcs.reports.report`, :mod:`mcs.reports.sweep_tables`
and :mod:`mcs.reports.comparisons`.
"""

from __future__ import annotations

import json

import matplotlib.pyplot as plt
import numpy as np

from mcs.analysis.convergence import CONVERGENCE_TAIL
from mcs.analysis.stats import mean_ci95
from mcs.experiments import LEARNED_METHODS, METHODS
from mcs.experiments.methods import bar_order, label, short_label, style
from mcs.model.config import ScenarioConfig
from mcs.reports.kan_functions import edge_functions, linear_fits


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over ``window`` episodes (shorter at the start)."""
    values = np.asarray(values, dtype=float)
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    cumsum = np.concatenate([[0.0], np.cumsum(values)])
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(idx - window, 0)
    return (cumsum[idx] - cumsum[lo]) / (idx - lo)


def _default_scenario(record: dict) -> bool:
    """The paper's scenario, trained with the default trainer (not an ablation)."""
    return not record["scenario"] and not record.get("trainer")


def curve_stats(records: list[dict], key: str, window: int = 200) -> dict[str, tuple]:
    """Per learned method: (episodes, mean, ci95, n_seeds) of a smoothed per-episode curve."""
    out = {}
    for method in LEARNED_METHODS:
        runs = [
            r["curves"][key]
            for r in records
            if r["method"] == method and _default_scenario(r) and len(r["curves"].get(key, ()))
        ]
        if not runs:
            continue
        length = min(len(run) for run in runs)
        smooth = np.stack([moving_average(np.asarray(run[:length]), window) for run in runs])
        mean, half = mean_ci95(smooth)
        out[method] = (np.arange(1, length + 1), mean, half, len(runs))
    return out


def _draw_bands(ax, data: dict[str, tuple]) -> None:
    """Each method's mean curve and its 95% band, from :func:`curve_stats`."""
    for method, (episodes, mean, half, n) in data.items():
        color = style(method)["color"]
        ax.plot(episodes, mean, color=color, label=f"{label(method)} (n={n})")
        ax.fill_between(episodes, mean - half, mean + half, color=color, alpha=0.2)


def plot_reward_curves(ax, records: list[dict], key: str, window: int = 200) -> dict[str, tuple]:
    """Fig. 3 (``key='user_reward'``) or Fig. 4 (``key='uav_reward'``): mean and 95% band over seeds."""
    data = curve_stats(records, key, window)
    if not data:
        raise ValueError(f"no learned-method records with a {key!r} curve at the default scenario")
    _draw_bands(ax, data)
    ax.set_xlabel("training episode")
    agent = "user" if key == "user_reward" else "UAV"
    ax.set_ylabel(f"mean {agent}-agent episode reward\n(moving average over {window} episodes)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return data


def point_stats(
    records: list[dict], parameter: str, default_value, metric: str = "processed_mbit_mean"
) -> dict[str, tuple]:
    """Per method: (x values, mean, ci95, n seeds per x) of ``metric`` against ``parameter``."""
    out = {}
    for method in METHODS:
        by_x: dict = {}
        for r in records:
            if r["method"] != method or r.get("trainer"):
                continue
            scenario = r["scenario"]
            if set(scenario) - {parameter}:
                continue
            x = scenario.get(parameter, default_value)
            by_x.setdefault(x, []).append(r["evaluation"][metric])
        if not by_x:
            continue
        xs = sorted(by_x)
        means, halves, counts = [], [], []
        for x in xs:
            mean, half = mean_ci95(np.asarray(by_x[x]))
            means.append(float(mean))
            halves.append(float(half))
            counts.append(len(by_x[x]))
        out[method] = (np.asarray(xs, dtype=float), np.asarray(means), np.asarray(halves), counts)
    return out


#: the metrics of every results figure and comparison, the book's capped processed data and the paper's
#: objective: a key of a record's evaluation -> (its name in the tables, its figures' axis label)
METRIC_NAMES = {
    "processed_mbit_mean": ("processed", "processed data per episode (Mbit)"),
    "objective_mbit_mean": ("objective", "the paper's objective per episode (Mbit)"),
}
#: A metric of :data:`METRIC_NAMES` -> its figures' axis label.
METRIC_AXES = {metric: axis for metric, (_, axis) in METRIC_NAMES.items()}


def plot_processed_vs(
    ax,
    records: list[dict],
    parameter: str,
    default_value,
    xscale: float = 1.0,
    xlabel: str = "",
    metric: str = "processed_mbit_mean",
) -> dict[str, tuple]:
    """Fig. 5 (``parameter='num_uavs'``) or Fig. 6 (``parameter='uav_cpu_hz'``, ``xscale=1e-9``), of
    ``metric`` (a key of :data:`~mcs.reports.plotting.METRIC_AXES`)."""
    if metric not in METRIC_AXES:
        raise ValueError(f"metric must be one of {tuple(METRIC_AXES)}, got {metric!r}")
    data = point_stats(records, parameter, default_value, metric)
    if not data:
        raise ValueError(f"no records varying {parameter!r}")
    for method, (xs, mean, half, counts) in data.items():
        drawn = style(method)
        ax.errorbar(
            xs * xscale,
            mean,
            yerr=half,
            capsize=3,
            label=f"{label(method)} (n={min(counts)})",
            color=drawn["color"],
            marker=drawn["marker"],
            ls=drawn.get("ls", "-"),
        )
    ax.set_xlabel(xlabel or parameter)
    ax.set_ylabel(METRIC_AXES[metric])
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return data


# --------------------------------------------------------------------------- chapters 9 and 10: selections,
# interval estimates of contrasts, claims and the state of the job list


NOT_MEASURED = "not yet measured"  # what a table or verdict says while its runs are missing


def select_records(
    records: list[dict], method: str, scenario: dict | None = None, trainer: dict | None = None
) -> list[dict]:
    """The records of ``method`` whose scenario and trainer overrides equal ``scenario`` and ``trainer``
    exactly (``None`` means no overrides: the default scenario, the default trainer), sorted by seed.
    The overrides are compared as a record stores them (JSON: a tuple is a list)."""
    scenario = json.loads(json.dumps(scenario or {}))
    trainer = json.loads(json.dumps(trainer or {}))
    chosen = [
        r
        for r in records
        if r["method"] == method and r.get("scenario", {}) == scenario and (r.get("trainer") or {}) == trainer
    ]
    return sorted(chosen, key=lambda r: r["seed"])


def evaluation_summary(
    records: list[dict], metrics: tuple[str, ...] = ("processed_mbit_mean", "violation_rate")
) -> dict:
    """Seeds and, per metric of the records' ``evaluation``, mean and 95% t-interval half-width over the
    records: ``{"n", "seeds", metric: (mean, ci95)}``; a metric is ``None`` when there are no records."""
    out: dict = {"n": len(records), "seeds": sorted(r["seed"] for r in records)}
    for metric in metrics:
        if not records:
            out[metric] = None
            continue
        mean, half = mean_ci95(np.asarray([r["evaluation"][metric] for r in records], dtype=float))
        out[metric] = (float(mean), float(half))
    return out


def job_status(jobs: list, records: list[dict]) -> list[dict]:
    """The jobs grouped by (method, scenario, trainer), with the seeds done (a record names the job)
    and missing, in the jobs' order.

    ``records`` are those of :func:`mcs.experiments.load_results <mcs.experiments.results.load_results>`: for
    records loaded from a folder this agrees with :func:`mcs.experiments.is_done
    <mcs.experiments.reproduction.is_done>` on that folder, and it describes exactly the records a figure was
    drawn from even while a running reproduction adds files.
    """
    names = {r["job"] for r in records}
    groups: dict = {}
    for job in jobs:
        key = (job.method, job.scenario, job.trainer)
        entry = groups.setdefault(
            key,
            {
                "method": job.method,
                "scenario": dict(job.scenario),
                "trainer": dict(job.trainer),
                "done": [],
                "missing": [],
            },
        )
        entry["done" if job.name in names else "missing"].append(job.seed)
    return list(groups.values())


def draw_not_measured(ax, message: str) -> None:
    """An empty panel that says what is not measured yet (a figure without data must say so)."""
    ax.text(
        0.5,
        0.5,
        message,
        ha="center",
        va="center",
        transform=ax.transAxes,
        fontsize=10,
        wrap=True,
        bbox=dict(boxstyle="round", facecolor="0.95", edgecolor="0.6"),
    )
    ax.set_xticks([])
    ax.set_yticks([])


# --------------------------------------------------------------------------- the figures of chapters 9 and 10


def plot_live_run(ax, curve: np.ndarray, iterations: int, tail: float = CONVERGENCE_TAIL) -> np.ndarray:
    """Chapter 9, "A small training run, live": every training episode's processed data, its mean per
    iteration and the tail of the convergence check shaded. Returns the means per iteration."""
    curve = np.asarray(curve, dtype=float)
    if iterations < 1 or curve.size % iterations:
        raise ValueError(f"iterations must divide the {curve.size} episodes of the curve, got {iterations}")
    if not 0 < tail < 1:
        raise ValueError(f"tail must be in (0, 1), got {tail}")
    per_iteration = curve.reshape(iterations, -1).mean(axis=1)
    size = curve.size // iterations
    ax.plot(
        np.arange(1, curve.size + 1),
        curve,
        ".",
        color="C3",
        alpha=0.25,
        ms=3,
        label="training episodes (exploring policy)",
    )
    ax.plot(
        np.arange(1, iterations + 1) * size,
        per_iteration,
        "-o",
        color="C3",
        ms=4,
        label=f"mean per iteration ({size} episodes)",
    )
    ax.axvspan(
        int(round((1 - tail) * curve.size)),
        curve.size,
        color="0.85",
        zorder=0,
        label=f"last {tail:.0%} of training",
    )
    ax.set_xlabel("training episode")
    ax.set_ylabel("processed data per episode (Mbit)")
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    return per_iteration


def plot_reward_panel(
    ax, records: list[dict], key: str, title: str = "", window: int = 200
) -> dict[str, tuple]:
    """Chapter 9, "Fig. 3 and Fig. 4": :func:`plot_reward_curves`, or a panel that says the curves are
    not measured yet when no record has them. Returns the curves drawn (``{}`` for none)."""
    if key not in ("user_reward", "uav_reward"):
        raise ValueError(f"key must be 'user_reward' or 'uav_reward', got {key!r}")
    data = curve_stats(records, key, window)
    if data:
        plot_reward_curves(ax, records, key, window)
    else:
        draw_not_measured(ax, "not yet measured:\nno committed curve run")
    ax.set_title(title, fontsize=10)
    return data


def plot_processed_curves(ax, records: list[dict], window: int = 200, tail: float = CONVERGENCE_TAIL) -> dict:
    """Chapter 9, "Fig. 3 and Fig. 4": the training episodes' processed data of the curve runs, mean
    and 95% band over seeds, with the tail of the convergence check shaded. Returns the curves."""
    data = curve_stats(records, "processed_mbit", window)
    if not data:
        draw_not_measured(ax, "no committed curve run yet")
        return data
    _draw_bands(ax, data)
    length = max(v[0][-1] for v in data.values())
    ax.axvspan((1 - tail) * length, length, color="0.9", zorder=0, label="tail of the convergence check")
    ax.set_xlabel("training episode")
    ax.set_ylabel(f"processed data per episode (Mbit)\n(trailing mean over {window} episodes)")
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    return data


def record_bars(
    records: list[dict], order: tuple[str, ...] | None = None, metric: str = "processed_mbit_mean"
) -> list[tuple[str, float, float, int]]:
    """Chapter 10, "The default scenario": ``(method, mean, ci95, seeds)`` of ``metric`` of the records
    at the default scenario and trainer, every method of ``order`` (default: the registered methods'
    bar order, :func:`mcs.experiments.methods.bar_order`) that has any."""
    bars = []
    for method in bar_order() if order is None else order:
        runs = select_records(records, method)
        if runs:
            mean, half = mean_ci95(np.asarray([r["evaluation"][metric] for r in runs]))
            bars.append((method, float(mean), float(half), len(runs)))
    return bars


def plot_bars(
    ax,
    bars: list[tuple[str, float, float, int]],
    title: str = "",
    ylabel: str = METRIC_AXES["processed_mbit_mean"],
) -> None:
    """Chapter 10, "The default scenario": one bar per method with its 95% interval, the mean and the
    number of seeds above it (``bars`` from :func:`record_bars`)."""
    if not bars:
        draw_not_measured(ax, "no committed run\nat the default scenario yet")
        ax.set_title(title, fontsize=10)
        return
    xs = np.arange(len(bars))
    ax.bar(
        xs,
        [b[1] for b in bars],
        yerr=[b[2] for b in bars],
        capsize=4,
        color=[style(b[0])["color"] for b in bars],
        alpha=0.85,
    )
    for x, (_, mean, half, n) in zip(xs, bars, strict=True):
        ax.text(x, mean + half + 15, f"{mean:.0f}\nn={n}", ha="center", va="bottom", fontsize=7)
    ax.set_xticks(xs, [short_label(b[0]) for b in bars], rotation=35, ha="right", fontsize=8)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.set_ylim(0, 1.2 * max(b[1] + b[2] for b in bars))
    ax.grid(alpha=0.3, axis="y")


def plot_sweep(
    ax,
    records: list[dict],
    parameter: str,
    values: tuple,
    xscale: float = 1.0,
    xlabel: str = "",
    title: str = "",
    metric: str = "processed_mbit_mean",
) -> dict[str, tuple]:
    """Chapter 10, "Fig. 5" (``parameter='num_uavs'``) and "Fig. 6" (``'uav_cpu_hz'``, ``xscale=1e-9``):
    :func:`plot_processed_vs` with every planned point ``values`` as a tick, measured or not, or a panel
    that says the sweep is not measured yet. Returns :func:`point_stats` of the sweep."""
    if not values:
        raise ValueError("values must list the planned points of the sweep")
    default_value = getattr(ScenarioConfig(), parameter)
    data = point_stats(records, parameter, default_value, metric)
    if data:
        plot_processed_vs(ax, records, parameter, default_value, xscale=xscale, xlabel=xlabel, metric=metric)
    else:
        draw_not_measured(ax, "not yet measured:\nno committed run of this sweep")
        ax.set_xlabel(xlabel or parameter)
    planned = np.asarray(values, dtype=float) * xscale
    step = np.diff(planned).min() if planned.size > 1 else 1.0
    ax.set_xticks(planned)
    ax.set_xlim(planned.min() - 0.5 * step, planned.max() + 0.5 * step)
    ax.set_title(title, fontsize=10)
    return data


def plot_kan_edges(ax, layer, inputs: np.ndarray, output: int, title: str = "") -> np.ndarray:
    """Every learned function ``phi_{output, i}`` of a KAN layer on the middle 98% of the values its
    input ``i`` took (``inputs`` (M, in), e.g. :func:`mcs.reports.kan_functions.layer_inputs`), each shifted
    to 0 at the median input so their shapes compare; the colour is the straight-line fit's R^2
    (:func:`mcs.reports.kan_functions.linear_fits`). Returns the R^2 of the output's edges (in,)."""

    r2 = linear_fits(layer, inputs)["r2"][output]
    cmap = plt.get_cmap("viridis")
    for i in range(layer.in_features):
        low, middle, high = np.quantile(inputs[:, i], [0.01, 0.5, 0.99])
        z = np.linspace(low, high, 101)
        values = edge_functions(layer, np.append(z, middle))[output, i]
        ax.plot(z, values[:-1] - values[-1], color=cmap(float(r2[i])), lw=1.2)
    ax.set_xlabel("KAN input z_i (its observed range)")
    ax.set_ylabel("phi(z) - phi(median z)")
    ax.set_title(title)
    ax.figure.colorbar(
        plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, 1)), ax=ax, label="R^2 of a line"
    )
    return r2
