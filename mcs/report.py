"""Tables, claims and verdicts of the results chapters (chapters 9 and 10), computed from result files.

Every table is a :class:`Table`: the book renders its HTML, and its text form (at most ``width``
characters a line, wide tables wrapped or split into column blocks) carries the same numbers, so
nbval checks them in both forms. The statistics come from :mod:`mcs.stats` (``mean_ci95``) and
:mod:`mcs.plotting` (``claim``, ``select_records``, ...); this module only selects, counts and formats
(book: Modelling decisions, 'Figures and intervals').
"""

from __future__ import annotations

import html
import inspect
import textwrap
from dataclasses import dataclass

import numpy as np

from mcs.config import ScenarioConfig
from mcs.convergence import CONVERGENCE_TAIL, CONVERGENCE_TOLERANCE, CONVERGENCE_WINDOW, convergence_change
from mcs.experiments import ABLATIONS, BUDGETS, LEARNED_METHODS, METHODS, compute_time, figure_jobs
from mcs.plotting import (
    METHOD_LABELS,
    NOT_MEASURED,
    evaluation_summary,
    job_status,
    select_records,
)
from mcs.stats import mean_ci95

# The widest printed line that fits the book's page in its monospace font.
TEXT_WIDTH = 80

PM = "\u00b1"  # the plus-minus sign of every interval in a table
# --------------------------------------------------------------------------- the table object


@dataclass
class Table:
    """A table of strings shown as HTML in the book and as monospace text in ``text/plain``.

    ``align`` has one letter per column, ``"l"`` or ``"r"`` (default: the first column left, the others
    right). The text form wraps headers and long cells at spaces and, when the columns still do not fit
    in ``width`` characters, repeats the first column in blocks of the others. Book: chapter 9,
    "The committed runs", and every table of chapters 9 and 10.
    """

    columns: tuple[str, ...]
    rows: list[tuple[str, ...]]
    title: str = ""
    notes: tuple[str, ...] = ()
    align: str = ""
    width: int = 88

    def __post_init__(self) -> None:
        self.columns = tuple(str(c) for c in self.columns)
        if not self.columns:
            raise ValueError("Table.columns must name at least one column")
        self.rows = [tuple(str(cell) for cell in row) for row in self.rows]
        bad = [i for i, row in enumerate(self.rows) if len(row) != len(self.columns)]
        if bad:
            raise ValueError(f"Table.rows {bad} do not have one cell per column ({len(self.columns)})")
        self.align = self.align or "l" + "r" * (len(self.columns) - 1)
        if len(self.align) != len(self.columns) or set(self.align) - {"l", "r"}:
            raise ValueError(f"Table.align must be one 'l' or 'r' per column, got {self.align!r}")
        if self.width < 20:
            raise ValueError(f"Table.width must be at least 20 characters, got {self.width}")
        self.notes = tuple(self.notes)

    # ---- text
    def _column_widths(self) -> list[int]:
        """Each column as wide as its header and its longest cell; while the table is wider than
        ``width``, first headers wrap (down to their longest word or the column's longest cell), then
        the widest column's cells wrap at spaces (down to 12 characters or their longest word)."""
        def longest_word(texts) -> int:
            return max([len(w) for text in texts for w in text.split()] + [1])

        cells = [max([len(row[i]) for row in self.rows] + [0]) for i in range(len(self.columns))]
        widths = [max(len(c), w) for c, w in zip(self.columns, cells, strict=True)]
        excess = sum(widths) + 2 * (len(widths) - 1) - self.width
        floors = [max(cells[i], longest_word([c])) for i, c in enumerate(self.columns)]
        for i in sorted(range(len(widths)), key=lambda i: floors[i] - widths[i]):
            if excess <= 0:
                break
            cut = min(widths[i] - floors[i], excess)
            widths[i] -= cut
            excess -= cut
        floors = [max(min(12, w), longest_word([c, *(row[i] for row in self.rows)]))
                  for i, (c, w) in enumerate(zip(self.columns, widths, strict=True))]
        while excess > 0:  # one character at a time from the widest column that can still wrap
            shrinkable = [i for i in range(len(widths)) if widths[i] > floors[i]]
            if not shrinkable:
                break
            widths[max(shrinkable, key=lambda i: widths[i])] -= 1
            excess -= 1
        return widths

    def _render_block(self, columns: list[int], widths: list[int]) -> list[str]:
        def wrap(text: str, width: int) -> list[str]:
            return textwrap.wrap(text, width, break_long_words=False, break_on_hyphens=False) or [""]

        def line(cells: list[str], heading: bool = False) -> list[str]:
            parts = [wrap(cell, widths[i]) for cell, i in zip(cells, columns, strict=True)]
            height = max(len(p) for p in parts)
            out = []
            for k in range(height):
                pieces = []
                for p, i in zip(parts, columns, strict=True):
                    text = p[k] if k < len(p) else ""
                    right = self.align[i] == "r" and not heading
                    pieces.append(text.rjust(widths[i]) if right else text.ljust(widths[i]))
                out.append("  ".join(pieces).rstrip())
            return out

        head = line([self.columns[i] for i in columns], heading=True)
        rule = "  ".join("-" * widths[i] for i in columns)
        return head + [rule] + [text for row in self.rows for text in line([row[i] for i in columns])]

    def text(self) -> str:
        """The monospace text form (what ``repr`` and nbval's ``text/plain`` show)."""
        widths = self._column_widths()
        blocks, current = [], [0]
        for i in range(1, len(self.columns)):
            if current != [0] and sum(widths[j] + 2 for j in current) + widths[i] > self.width:
                blocks.append(current)
                current = [0]
            current.append(i)
        blocks.append(current)
        lines = textwrap.wrap(self.title, self.width) if self.title else []
        for k, block in enumerate(blocks):
            if k:
                lines.append("")
            lines += self._render_block(block, widths)
        for note in self.notes:
            lines += textwrap.wrap(note, self.width, break_long_words=False, break_on_hyphens=False)
        return "\n".join(lines)

    def __repr__(self) -> str:
        return self.text()

    def __str__(self) -> str:
        return self.text()

    # ---- HTML
    def _repr_html_(self) -> str:
        def cell(tag: str, text: str, i: int) -> str:
            style = ' style="text-align: right"' if self.align[i] == "r" and tag == "td" else ""
            return f"<{tag}{style}>{html.escape(text)}</{tag}>"

        head = "".join(cell("th", c, i) for i, c in enumerate(self.columns))
        body = "".join("<tr>" + "".join(cell("td", c, i) for i, c in enumerate(row)) + "</tr>" for row in self.rows)
        title = f"<p><strong>{html.escape(self.title)}</strong></p>" if self.title else ""
        notes = "".join(f"<p>{html.escape(n)}</p>" for n in self.notes)
        return (f'<div class="mcs-table">{title}<table class="dataframe" style="font-size: 0.85em">'
                f"<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>{notes}</div>")


def interval(mean: float, half: float, digits: int = 1) -> str:
    """``"mean ± half"`` rounded to ``digits`` decimals (chapter 9, "Statistics over seeds")."""
    if digits < 0:
        raise ValueError(f"digits must be >= 0, got {digits}")
    return f"{mean:.{digits}f} {PM} {half:.{digits}f}"


def mean_interval(values, digits: int = 1) -> str:
    """Mean and 95% t-interval of ``values``, ``"27.3 ± 0.5"``, or ``"not yet measured"`` for no values
    (chapter 9, "Statistics over seeds", eq. eq-ch9-ci; ``mcs.stats.mean_ci95``)."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return NOT_MEASURED
    mean, half = mean_ci95(values)
    return interval(float(mean), float(half), digits)


def label(method: str) -> str:
    """The display name of a method (``mcs.plotting.METHOD_LABELS``), the method itself if unknown."""
    return METHOD_LABELS.get(method, method)


# --------------------------------------------------------------------------- chapter 9: runs and their cost


def budget_summary(records: list[dict], budget: str = "paper") -> str:
    """What the committed files are and what the budget means (chapter 9, first cell)."""
    if budget not in BUDGETS:
        raise ValueError(f"budget must be one of {tuple(BUDGETS)}, got {budget!r}")
    spec = BUDGETS[budget]
    return (f"{len(records)} result records of the {budget!r} budget\n"
            f"budget {budget!r}: {spec.episodes} training episodes per run ({spec.num_envs} environments), "
            f"{spec.eval_episodes} test episodes\n(and as many validation episodes); seeds planned: "
            f"{spec.curve_seeds} per curve, {spec.point_seeds} per study")


def trainer_label(trainer: dict | None) -> str:
    """The name of a trainer override in ``mcs.experiments.ABLATIONS``; ``"default"`` for none
    (chapter 9, "The committed runs")."""
    if not trainer:
        return "default"
    return next((name for name, overrides in ABLATIONS.items() if overrides == trainer), "default")


def job_status_table(title: str, jobs: list, records: list[dict]) -> Table:
    """Which planned jobs have a committed result file, per method and trainer override
    (chapter 9, "The committed runs"; ``mcs.plotting.job_status``)."""
    status = job_status(jobs, records)
    done = sum(len(s["done"]) for s in status)
    rows = [(label(s["method"]), trainer_label(s["trainer"]), ", ".join(map(str, s["done"])) or "-",
             ", ".join(map(str, s["missing"])) or "none") for s in status]
    return Table(("method", "trainer", "seeds done", "seeds missing"), rows,
                 title=f"{title}: {done} of {len(jobs)} runs committed", align="llll")


def cost_table(records: list[dict], workers: int = 2) -> Table:
    """What the result files cost, per method and in total, from their ``wall_s``
    (chapter 9, "The committed runs"; ``mcs.experiments.compute_time``)."""
    cost = compute_time(records, workers=workers)
    rows = [(label(m), str(r["jobs"]), f"{r['seconds'] / 3600:.2f}", f"{r['mean_s']:.0f}")
            for m, r in cost["per_method"].items()]
    rows.append(("all", str(cost["jobs"]), f"{cost['seconds'] / 3600:.2f}", ""))
    return Table(("method", "jobs", "CPU-hours", "s per job"), rows,
                 notes=(f"shared between {workers} workers that are never idle: "
                        f"{cost['hours_on_workers']:.2f} hours",))


# --------------------------------------------------------------------------- chapter 9: curves


def live_run_summary(curve: np.ndarray, iterations: int) -> str:
    """A short training run in two lines: the mean processed data of its first and last iteration
    (rounded to 10 Mbit) and its convergence check (chapter 9, "A small training run, live")."""
    curve = np.asarray(curve, dtype=float)
    if iterations < 1 or curve.size % iterations:
        raise ValueError(f"iterations must divide the {curve.size} episodes of the curve, got {iterations}")
    per_iteration = curve.reshape(iterations, -1).mean(axis=1)
    change = convergence_change(curve)
    return (f"processed data of the exploring policy (Mbit per episode): first iteration "
            f"{10 * round(per_iteration[0] / 10):.0f},\n  last iteration {10 * round(per_iteration[-1] / 10):.0f}\n"
            f"convergence check (windows of {CONVERGENCE_WINDOW} episodes, last {CONVERGENCE_TAIL:.0%}): "
            f"change {100 * change:+.0f}%,\n  converged (|change| < {CONVERGENCE_TOLERANCE:.0%}): "
            f"{abs(change) < CONVERGENCE_TOLERANCE}")


def start_mean(record: dict, key: str, window: int = CONVERGENCE_WINDOW) -> float:
    """The mean of a run's curve ``key`` over its first ``window`` episodes (chapter 9, "Fig. 3 and Fig.
    4: the reward curves")."""
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    return float(np.asarray(record["curves"][key])[:window].mean())


def final_mean(record: dict, key: str, fraction: float = 0.1) -> float:
    """The mean of a run's curve ``key`` over its last ``fraction`` of episodes (at least one)
    (chapter 9, "Fig. 3 and Fig. 4: the reward curves")."""
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction must be in (0, 1], got {fraction}")
    curve = np.asarray(record["curves"][key])
    return float(curve[-max(1, int(round(fraction * curve.size))):].mean())


def run_convergence(record: dict) -> float | None:
    """The convergence change (eq. eq-ch9-conv) of a run's processed-data curve, or ``None`` when the
    run is too short for its windows (chapter 9, "A small training run, live")."""
    try:
        return convergence_change(record["curves"]["processed_mbit"])
    except ValueError:  # the curve is shorter than the check's windows
        return None


def by_label(groups: dict[str, list]) -> dict[str, list]:
    """The same groups keyed by the methods' display names (chapter 9, the tables of the curve runs)."""
    return {label(m): runs for m, runs in groups.items()}


def curve_runs(records: list[dict], methods: tuple[str, ...] = LEARNED_METHODS) -> dict[str, list[dict]]:
    """Per method, its default-scenario, default-trainer runs that have training curves, by seed
    (chapter 9, the curve runs of the paper's Fig. 3 and Fig. 4)."""
    return {m: [r for r in select_records(records, m) if len(r["curves"].get("processed_mbit", ()))] for m in methods}


def reward_table(runs: dict[str, list[dict]]) -> Table:
    """Per method, the user and UAV reward over the first episodes and over the last 10% of training,
    mean and 95% interval over seeds (chapter 9, "Fig. 3 and Fig. 4: the reward curves")."""
    rows = []
    for m, rs in runs.items():
        cells = []
        for key in ("user_reward", "uav_reward"):
            cells += [mean_interval([start_mean(r, key) for r in rs]), mean_interval([final_mean(r, key) for r in rs])]
        rows.append((label(m), str(len(rs)), *cells))
    return Table(("method", "seeds", f"user: first {CONVERGENCE_WINDOW}", "user: last 10%",
                  f"UAV: first {CONVERGENCE_WINDOW}", "UAV: last 10%"), rows,
                 title=f"episode reward, first {CONVERGENCE_WINDOW} episodes and last 10% of training, "
                       f"mean {PM} 95% CI over seeds")


def convergence_table(groups: dict[str, list[dict]]) -> Table:
    """Per group of runs, the convergence change (eq. eq-ch9-conv) of every seed and whether all are
    below the tolerance (chapter 9, "Fig. 3 and Fig. 4" and the studies)."""
    rows = []
    for name, rs in groups.items():
        changes = [(r["seed"], run_convergence(r)) for r in rs]
        measured = [(s, c) for s, c in changes if c is not None]
        if not measured:
            rows.append((name, NOT_MEASURED, ""))
            continue
        per_seed = ", ".join(f"{s}: {100 * c:+.1f}%" for s, c in measured)
        rows.append((name, per_seed, str(all(abs(c) < CONVERGENCE_TOLERANCE for _, c in measured))))
    return Table(("runs", f"change over the last {CONVERGENCE_TAIL:.0%}, per seed",
                  f"all below {CONVERGENCE_TOLERANCE:.0%}"), rows, align="llr",
                 title=f"convergence check of the processed data (eq-ch9-conv): windows of "
                       f"{CONVERGENCE_WINDOW} episodes")


# --------------------------------------------------------------------------- chapter 9: evaluations and studies


def study_groups(records: list[dict], spec: list[tuple[str, str, dict | None]]) -> dict[str, list[dict]]:
    """``{label: runs}`` for ``(label, method, trainer overrides)`` triples at the default scenario
    (chapter 9, "Sensitivity to the learning rate and to the seed"; ``mcs.plotting.select_records``)."""
    return {name: select_records(records, method, trainer=trainer) for name, method, trainer in spec}


def evaluation_table(groups: dict[str, list[dict]], title: str = "") -> Table:
    """Per group of runs: its seeds, processed data and violation rate of the mean-action evaluation,
    mean and 95% interval over seeds (chapter 9, "Fig. 3 and Fig. 4" and the studies)."""
    rows = []
    for name, runs in groups.items():
        if not runs:
            rows.append((name, NOT_MEASURED, "", ""))
            continue
        s = evaluation_summary(runs)
        rows.append((name, ", ".join(map(str, s["seeds"])), interval(*s["processed_mbit_mean"]),
                     interval(*s["violation_rate"], digits=3)))
    return Table(("runs", "seeds", "processed (Mbit)", "violation rate"), rows, title=title, align="llrr")


def seed_table(runs: dict[str, list[dict]]) -> Table:
    """Every run's own evaluation: processed data with its 95% interval over the evaluation episodes,
    and the violation rate (chapter 9, "Sensitivity to the learning rate and to the seed")."""
    rows = [(label(m), str(r["seed"]), interval(r["evaluation"]["processed_mbit_mean"],
                                                r["evaluation"]["processed_mbit_ci95"]),
             f"{r['evaluation']['violation_rate']:.3f}") for m, rs in runs.items() for r in rs]
    return Table(("method", "seed", "processed (Mbit, over episodes)", "violation rate"), rows, align="lrrr")


def seed_spread_table(runs: dict[str, list[dict]]) -> Table:
    """Per method, the standard deviation and range of the seeds' evaluations: the noise of training
    (chapter 9, "Sensitivity to the learning rate and to the seed")."""
    rows = []
    for m, rs in runs.items():
        scores = np.asarray([r["evaluation"]["processed_mbit_mean"] for r in rs], dtype=float)
        if scores.size == 0:
            rows.append((label(m), NOT_MEASURED, ""))
            continue
        std = f"{scores.std(ddof=1):.1f}" if scores.size > 1 else "needs 2 seeds"
        rows.append((label(m), std, f"{scores.max() - scores.min():.1f}"))
    return Table(("method", "std across seeds (Mbit)", "range (Mbit)"), rows)


# --------------------------------------------------------------------------- the trainer's benchmark report


def docstring(obj, width: int | None = None) -> str:
    """``obj``'s docstring with each paragraph refilled to ``width`` characters (default
    :data:`TEXT_WIDTH`), so that a chapter can print it inside the page (chapter 9, "The reward curves")."""
    width = TEXT_WIDTH if width is None else width
    if isinstance(width, bool) or not isinstance(width, int) or width < 20:
        raise ValueError(f"width must be an integer of at least 20, got {width!r}")
    if not obj.__doc__:
        raise ValueError(f"obj: {obj!r} has no docstring")
    paragraphs = inspect.cleandoc(obj.__doc__).split("\n\n")
    return "\n\n".join(textwrap.fill(" ".join(p.split()), width, break_on_hyphens=False) for p in paragraphs)


def sb3_tuning_table(tuning: dict) -> Table:
    """The SB3 PPO tuning record (``book/results/sb3_tuning.json``): every variant's evaluation
    (chapter 9, "What was tuned, and on what")."""
    rows = [(row["name"], "diverged (NaN policy)", "") if row["diverged"] else
            (row["name"], interval(row["processed_mbit"], row["processed_mbit_ci95"]), f"{row['violation_rate']:.3f}")
            for row in tuning["rows"]]
    return Table(("SB3 PPO variant", "processed (Mbit)", "violation rate"), rows,
                 title=f"SB3 PPO tuning: {tuning['episodes']} episodes, seed {tuning['seed']}, "
                       f"mean action on 64 held-out episodes", notes=(f"best: {tuning['best']}",))


# --------------------------------------------------------------------------- chapter 10: the sweeps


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
    return (f"{len(records)} result records of the {budget!r} budget\n"
            f"default scenario: K = {default.num_users} users, U = {default.num_uavs} UAVs, "
            f"f_u^max = {default.uav_cpu_hz / 1e9:g} GHz, B_u = {default.bandwidth_hz / 1e6:g} MHz\n"
            f"the paper's Fig. 5: U in {spec.fig5_num_uavs}\n"
            f"the paper's Fig. 6: f_u^max in {tuple(f / 1e9 for f in spec.fig6_uav_cpu_hz)} GHz\n"
            f"{spec.point_seeds} seeds planned per point and method")


def coverage_table(records: list[dict], figure: str, budget: str = "paper") -> Table:
    """Done / planned seeds per method and point of the paper's sweep figure ``figure`` (``"5"`` or
    ``"6"``) (chapter 10, "What is measured"; ``mcs.plotting.job_status``)."""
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
            entry = next(s for s in status if s["method"] == method and s["scenario"] == sweep_point(parameter, x))
            done, planned = len(entry["done"]), len(entry["done"]) + len(entry["missing"])
            done_total, planned_total = done_total + done, planned_total + planned
            cells.append(f"{done}/{planned}")
        rows.append((label(method), *cells))
    return Table(("method", *(point_label(parameter, x) for x in values)), rows,
                 title=f"the paper's Fig. {figure} ({parameter}): done / planned seeds",
                 notes=(f"{done_total} of {planned_total} planned runs committed",))


def sweep_table(data: dict[str, tuple], parameter: str, xscale: float = 1.0, what: str = "processed data") -> Table:
    """Mean and 95% interval (rounded to Mbit) and seeds of every point of a sweep, one row per method,
    from :func:`mcs.plotting.point_stats` or :func:`mcs.plotting.plot_sweep` (chapter 10, "The number
    of UAVs" and "The UAVs' CPU frequency")."""
    xs = sorted({float(x) for xs_, *_ in data.values() for x in xs_})
    rows = []
    for method in METHODS:
        if method not in data:
            rows.append((label(method), *([NOT_MEASURED] + [""] * (len(xs) - 1))))
            continue
        px, mean, half, counts = data[method]
        by_x = {float(x): f"{m:.0f} {PM} {h:.0f} ({n})" for x, m, h, n in zip(px, mean, half, counts, strict=True)}
        rows.append((label(method), *(by_x.get(x, "-") for x in xs)))
    names = [point_label(parameter, int(x) if parameter == "num_uavs" else x) for x in xs]
    return Table(("method", *names), rows, title=f"{what} (Mbit per episode), mean {PM} 95% CI (seeds)")


# --------------------------------------------------------------------------- chapter 10: every method at one point


def method_table(records: list[dict], methods: tuple[str, ...] = METHODS, scenario: dict | None = None) -> Table:
    """Processed data, the paper's objective and the violation rate per method at one point (default:
    the paper's scenario), mean and 95% interval over seeds (chapter 10, "The default scenario")."""
    rows = []
    for method in methods:
        runs = select_records(records, method, scenario)
        if not runs:
            rows.append((label(method), "0", NOT_MEASURED, "", ""))
            continue
        cells = [mean_interval([r["evaluation"][key] for r in runs], digits)
                 for key, digits in (("processed_mbit_mean", 1), ("objective_mbit_mean", 1), ("violation_rate", 3))]
        rows.append((label(method), str(len(runs)), *cells))
    return Table(("method", "seeds", "processed (Mbit)", "objective (Mbit)", "violation rate"), rows,
                 title=f"test episodes, mean {PM} 95% CI over seeds")
