"""The tables of the paper's sweeps (chapter 10), computed from result files: which points are
measured, every point's mean and interval per method, and the scenario overrides that name a point.

The tables are :class:`mcs.reports.table.Table`; the selection of the records is :mod:`mcs.reports.plotting`'s
(``job_status``, ``point_stats``), and the figures' jobs are :func:`mcs.experiments.figure_jobs
<mcs.experiments.jobs.figure_jobs>`.
"""

from __future__ import annotations

from mcs.experiments import BUDGETS, METHODS, figure_jobs
from mcs.experiments.methods import label
from mcs.model.config import ScenarioConfig
from mcs.reports.plotting import NOT_MEASURED, job_status
from mcs.reports.table import PM, Table

SWEEPS = {"5": "num_uavs", "6": "uav_cpu_hz"}  # the parameter each of the paper's sweep figures varies


def point_label(parameter: str, x) -> str:
    """How a point of a sweep is written in the tables: ``"U=2"`` or ``"4 GHz"`` (chapter 10)."""
    if parameter == "num_uavs":
        return f"U={x}"
    if parameter == "uav_cpu_hz":
        return f"{x / 1e9:g} GHz"
    raise ValueError(f"parameter must be one of {tuple(SWEEPS.values())}, got {parameter!r}")


def sweep_point(parameter: str, x) -> dict:
    """The scenario overrides of the point ``parameter = x`` of a sweep: ``{}`` at the paper's default
    (chapter 10, "What is measured"; the naming of ``mcs.experiments.figure_jobs``)."""
    if not hasattr(ScenarioConfig(), parameter):
        raise ValueError(f"parameter must be a ScenarioConfig field, got {parameter!r}")
    return {} if getattr(ScenarioConfig(), parameter) == x else {parameter: x}


def scenario_summary(records: list[dict], budget: str = "paper") -> str:
    """How many result files there are, the default scenario and the points of the two sweeps
    (chapter 10, first cell)."""
    if budget not in BUDGETS:
        raise ValueError(f"budget must be one of {tuple(BUDGETS)}, got {budget!r}")
    spec, default = BUDGETS[budget], ScenarioConfig()
    return (
        f"{len(records)} result records of the {budget!r} budget\n"
        f"default scenario: K = {default.num_users} users, U = {default.num_uavs} UAVs, "
        f"f_u^max = {default.uav_cpu_hz / 1e9:g} GHz, B_u = {default.bandwidth_hz / 1e6:g} MHz\n"
        f"the paper's Fig. 5: U in {spec.fig5_num_uavs}\n"
        f"the paper's Fig. 6: f_u^max in {tuple(f / 1e9 for f in spec.fig6_uav_cpu_hz)} GHz\n"
        f"{spec.point_seeds} seeds planned per point and method"
    )


def coverage_table(records: list[dict], figure: str, budget: str = "paper") -> Table:
    """Done / planned seeds per method and point of the paper's sweep figure ``figure`` (``"5"`` or
    ``"6"``) (chapter 10, "What is measured"; ``mcs.reports.plotting.job_status``)."""
    if figure not in SWEEPS:
        raise ValueError(f"figure must be one of {tuple(SWEEPS)} (the paper's sweeps), got {figure!r}")
    parameter = SWEEPS[figure]
    spec = BUDGETS[budget]
    values = spec.fig5_num_uavs if figure == "5" else spec.fig6_uav_cpu_hz
    status = job_status(figure_jobs(figure, budget), records)
    rows, done_total, planned_total = [], 0, 0
    for method in METHODS:
        cells = []
        for x in values:
            entry = next(
                s for s in status if s["method"] == method and s["scenario"] == sweep_point(parameter, x)
            )
            done, planned = len(entry["done"]), len(entry["done"]) + len(entry["missing"])
            done_total, planned_total = done_total + done, planned_total + planned
            cells.append(f"{done}/{planned}")
        rows.append((label(method), *cells))
    return Table(
        ("method", *(point_label(parameter, x) for x in values)),
        rows,
        title=f"the paper's Fig. {figure} ({parameter}): done / planned seeds",
        notes=(f"{done_total} of {planned_total} planned runs committed",),
    )


def sweep_table(
    data: dict[str, tuple], parameter: str, xscale: float = 1.0, what: str = "processed data"
) -> Table:
    """Mean and 95% interval (rounded to Mbit) and seeds of every point of a sweep, one row per method,
    from :func:`mcs.reports.plotting.point_stats` or :func:`mcs.reports.plotting.plot_sweep` (chapter 10, "The
    number of UAVs" and "The UAVs' CPU frequency")."""
    xs = sorted({float(x) for xs_, *_ in data.values() for x in xs_})
    rows = []
    for method in METHODS:
        if method not in data:
            rows.append((label(method), *([NOT_MEASURED] + [""] * (len(xs) - 1))))
            continue
        px, mean, half, counts = data[method]
        by_x = {
            float(x): f"{m:.0f} {PM} {h:.0f} ({n})" for x, m, h, n in zip(px, mean, half, counts, strict=True)
        }
        rows.append((label(method), *(by_x.get(x, "-") for x in xs)))
    names = [point_label(parameter, int(x) if parameter == "num_uavs" else x) for x in xs]
    return Table(("method", *names), rows, title=f"{what} (Mbit per episode), mean {PM} 95% CI (seeds)")
