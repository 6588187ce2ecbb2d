"""The tables and summaries of the results chapters (chapters 9 and 10) that describe runs, computed
from result files: what was run and what it cost, the training curves and their convergence, the
evaluations per method, seed and study, and the violations per constraint.

Every table is a :class:`mcs.reports.table.Table`. The statistics come from :mod:`mcs.analysis.stats`
(``mean_ci95``) and the records from :mod:`mcs.reports.plotting` (``select_records``, ``job_status``, ...);
this module only selects, counts and formats (book: Modelling decisions, 'Figures and intervals'). The
chapters call everything as ``report.X``: the table object and its cells (:mod:`mcs.reports.table`) and the
sweeps' tables (:mod:`mcs.reports.sweep_tables`) are importable from here too. Comparisons between methods are
in :mod:`mcs.reports.comparisons`.
"""

from __future__ import annotations

import numpy as np

from mcs.analysis.convergence import (
    CONVERGENCE_TAIL,
    CONVERGENCE_TOLERANCE,
    CONVERGENCE_WINDOW,
    convergence_change,
)
from mcs.analysis.stats import mean_ci95
from mcs.experiments import ABLATIONS, BUDGETS, LEARNED_METHODS, METHODS, compute_time
from mcs.experiments.methods import label
from mcs.reports.plotting import NOT_MEASURED, evaluation_summary, job_status, select_records
from mcs.reports.sweep_tables import (
    SWEEPS,
    coverage_table,
    point_label,
    scenario_summary,
    sweep_point,
    sweep_table,
)
from mcs.reports.table import PM, TEXT_WIDTH, Table, docstring, interval, mean_interval

__all__ = [
    # re-exported: the table object and its cells, the sweeps' tables, the interval of a mean
    "NOT_MEASURED",
    "PM",
    "SWEEPS",
    "TEXT_WIDTH",
    "Table",
    "coverage_table",
    "docstring",
    "interval",
    "label",
    "mean_ci95",
    "mean_interval",
    "point_label",
    "scenario_summary",
    "sweep_point",
    "sweep_table",
    # this module's
    "UAV_SLOT",
    "USER_SLOT",
    "budget_summary",
    "by_label",
    "convergence_table",
    "cost_table",
    "curve_runs",
    "evaluation_table",
    "final_mean",
    "job_status_table",
    "live_run_summary",
    "method_table",
    "network_groups",
    "network_table",
    "reward_table",
    "run_convergence",
    "sb3_tuning_table",
    "seed_spread_table",
    "seed_table",
    "start_mean",
    "study_cost_table",
    "study_groups",
    "trainer_label",
    "violation_type_table",
]


# ---------------------------------------- chapter 9: runs and their cost


def budget_summary(records: list[dict], budget: str = "paper") -> str:
    """What the committed files are and what the budget means (chapter 9, first cell)."""
    if budget not in BUDGETS:
        raise ValueError(f"budget must be one of {tuple(BUDGETS)}, got {budget!r}")
    spec = BUDGETS[budget]
    return (
        f"{len(records)} result records of the {budget!r} budget\n"
        f"budget {budget!r}: {spec.episodes} training episodes per run ({spec.num_envs} environments), "
        f"{spec.eval_episodes} test episodes\n(and as many validation episodes); seeds planned: "
        f"{spec.curve_seeds} per curve, {spec.point_seeds} per study"
    )


def trainer_label(trainer: dict | None) -> str:
    """The name of a trainer override in ``mcs.experiments.ABLATIONS``; ``"default"`` for none
    (chapter 9, "The committed runs")."""
    if not trainer:
        return "default"
    return next((name for name, overrides in ABLATIONS.items() if overrides == trainer), "default")


def job_status_table(title: str, jobs: list, records: list[dict]) -> Table:
    """Which planned jobs have a committed result file, per method and trainer override
    (chapter 9, "The committed runs"; ``mcs.reports.plotting.job_status``)."""
    status = job_status(jobs, records)
    done = sum(len(s["done"]) for s in status)
    rows = [
        (
            label(s["method"]),
            trainer_label(s["trainer"]),
            ", ".join(map(str, s["done"])) or "-",
            ", ".join(map(str, s["missing"])) or "none",
        )
        for s in status
    ]
    return Table(
        ("method", "trainer", "seeds done", "seeds missing"),
        rows,
        title=f"{title}: {done} of {len(jobs)} runs committed",
        align="llll",
    )


def cost_table(records: list[dict], workers: int = 2) -> Table:
    """What the result files cost, per method and in total, from their ``wall_s``
    (chapter 9, "The committed runs"; ``mcs.experiments.compute_time``)."""
    cost = compute_time(records, workers=workers)
    rows = [
        (label(m), str(r["jobs"]), f"{r['seconds'] / 3600:.2f}", f"{r['mean_s']:.0f}")
        for m, r in cost["per_method"].items()
    ]
    rows.append(("all", str(cost["jobs"]), f"{cost['seconds'] / 3600:.2f}", ""))
    return Table(
        ("method", "jobs", "CPU-hours", "s per job"),
        rows,
        notes=(
            f"shared between {workers} workers that are never idle: {cost['hours_on_workers']:.2f} hours",
        ),
    )


def study_cost_table(
    bench: dict, records: list[dict], methods: tuple[str, ...], seeds: int, scenario: dict
) -> Table:
    """What ``seeds`` jobs of each method cost at the large network of the study (``scenario``, its
    overrides, the compact state among them), from a training benchmark (``bench``, the report of
    ``python -m benchmarks.large``) and the committed records (chapter 10, "A network five times
    larger"). A method with committed records there is costed by their mean ``wall_s``; a learned
    method without, by its measured iteration with the compact state times the iterations of a job.
    Beside it, for a learned method, what its job would cost with the paper's state, that iteration
    against the paper's network's, and the critics' share of the update in the three measurements."""
    iterations = bench["settings"]["job_iterations"]
    measured = {(row["method"], row["scenario"]): row for row in bench["rows"]}
    rows, total = [], 0.0
    for method in methods:
        runs = select_records(records, method, scenario)
        compact = measured.get((method, "large-compact"))  # benchmarked: a learned method
        if runs:
            hours = float(np.mean([r["wall_s"] for r in runs])) / 3600
            source = f"mean wall time of {len(runs)} committed job(s)"
        elif compact:
            hours = compact["iteration_s"] * iterations / 3600
            source = f"{iterations} iterations of {compact['iteration_s']:.1f} s"
        else:
            rows.append((label(method), NOT_MEASURED, "", "", "", "", ""))
            continue
        paper_state = ratio = critics = ""
        if compact:
            paper, large = measured[(method, "paper")], measured[(method, "large")]
            paper_state = f"{large['iteration_s'] * iterations / 3600:.2f}"
            ratio = f"{large['iteration_s'] / paper['iteration_s']:.1f}"
            critics = " / ".join(
                f"{100 * row['critic_s'] / row['update_s']:.0f}%" for row in (paper, large, compact)
            )
        total += seeds * hours
        rows.append(
            (label(method), source, f"{hours:.2f}", f"{seeds * hours:.1f}", paper_state, ratio, critics)
        )
    rows.append(("all", "", "", f"{total:.1f}", "", "", ""))
    return Table(
        (
            "method",
            "one job (compact state)",
            "CPU-hours per job",
            f"CPU-hours, {seeds} seeds",
            "CPU-hours per job, paper's state",
            "x the paper's network's iteration, paper's state",
            "critics' share of the update (paper's network / large / large, compact)",
        ),
        rows,
        title="the cost of the large network's jobs, one torch thread per job",
        notes=("a learned method's hours from the benchmark count its training alone, not its evaluation",),
    )


# ---------------------------------------- chapter 9: curves


def live_run_summary(curve: np.ndarray, iterations: int) -> str:
    """A short training run in two lines: the mean processed data of its first and last iteration
    (rounded to 10 Mbit) and its convergence check (chapter 9, "A small training run, live")."""
    curve = np.asarray(curve, dtype=float)
    if iterations < 1 or curve.size % iterations:
        raise ValueError(f"iterations must divide the {curve.size} episodes of the curve, got {iterations}")
    per_iteration = curve.reshape(iterations, -1).mean(axis=1)
    change = convergence_change(curve)
    return (
        f"processed data of the exploring policy (Mbit per episode): first iteration "
        f"{10 * round(per_iteration[0] / 10):.0f},\n"
        f"  last iteration {10 * round(per_iteration[-1] / 10):.0f}\n"
        f"convergence check (windows of {CONVERGENCE_WINDOW} episodes, last {CONVERGENCE_TAIL:.0%}): "
        f"change {100 * change:+.0f}%,\n  converged (|change| < {CONVERGENCE_TOLERANCE:.0%}): "
        f"{abs(change) < CONVERGENCE_TOLERANCE}"
    )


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
    return float(curve[-max(1, int(round(fraction * curve.size))) :].mean())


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
    return {
        m: [r for r in select_records(records, m) if len(r["curves"].get("processed_mbit", ()))]
        for m in methods
    }


def reward_table(runs: dict[str, list[dict]]) -> Table:
    """Per method, the user and UAV reward over the first episodes and over the last 10% of training,
    mean and 95% interval over seeds (chapter 9, "Fig. 3 and Fig. 4: the reward curves")."""
    rows = []
    for m, rs in runs.items():
        cells = []
        for key in ("user_reward", "uav_reward"):
            cells += [
                mean_interval([start_mean(r, key) for r in rs]),
                mean_interval([final_mean(r, key) for r in rs]),
            ]
        rows.append((label(m), str(len(rs)), *cells))
    return Table(
        (
            "method",
            "seeds",
            f"user: first {CONVERGENCE_WINDOW}",
            "user: last 10%",
            f"UAV: first {CONVERGENCE_WINDOW}",
            "UAV: last 10%",
        ),
        rows,
        title=f"episode reward, first {CONVERGENCE_WINDOW} episodes and last 10% of training, "
        f"mean {PM} 95% CI over seeds",
    )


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
    return Table(
        (
            "runs",
            f"change over the last {CONVERGENCE_TAIL:.0%}, per seed",
            f"all below {CONVERGENCE_TOLERANCE:.0%}",
        ),
        rows,
        align="llr",
        title=f"convergence check of the processed data (eq-ch9-conv): windows of "
        f"{CONVERGENCE_WINDOW} episodes",
    )


# ---------------------------------------- chapter 9: evaluations and studies


def study_groups(records: list[dict], spec: list[tuple[str, str, dict | None]]) -> dict[str, list[dict]]:
    """``{label: runs}`` for ``(label, method, trainer overrides)`` triples at the default scenario
    (chapter 9, "Sensitivity to the learning rate and to the seed";
    ``mcs.reports.plotting.select_records``)."""
    return {name: select_records(records, method, trainer=trainer) for name, method, trainer in spec}


def network_groups(
    records: list[dict], methods: tuple[str, ...], points: dict[str, dict]
) -> dict[str, list[dict]]:
    """``{"METHOD, POINT": runs}`` for every method at every named point (``{name: scenario overrides}``;
    chapter 10, "A network five times larger")."""
    return {
        f"{label(method)}, {name}": select_records(records, method, point)
        for method in methods
        for name, point in points.items()
    }


def evaluation_table(groups: dict[str, list[dict]], title: str = "") -> Table:
    """Per group of runs: its seeds, processed data and violation rate of the mean-action evaluation,
    mean and 95% interval over seeds (chapter 9, "Fig. 3 and Fig. 4" and the studies)."""
    rows = []
    for name, runs in groups.items():
        if not runs:
            rows.append((name, NOT_MEASURED, "", ""))
            continue
        s = evaluation_summary(runs)
        rows.append(
            (
                name,
                ", ".join(map(str, s["seeds"])),
                interval(*s["processed_mbit_mean"]),
                interval(*s["violation_rate"], digits=3),
            )
        )
    return Table(("runs", "seeds", "processed (Mbit)", "violation rate"), rows, title=title, align="llrr")


def seed_table(runs: dict[str, list[dict]]) -> Table:
    """Every run's own evaluation: processed data with its 95% interval over the evaluation episodes,
    and the violation rate (chapter 9, "Sensitivity to the learning rate and to the seed")."""
    rows = [
        (
            label(m),
            str(r["seed"]),
            interval(r["evaluation"]["processed_mbit_mean"], r["evaluation"]["processed_mbit_ci95"]),
            f"{r['evaluation']['violation_rate']:.3f}",
        )
        for m, rs in runs.items()
        for r in rs
    ]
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


# ---------------------------------------- chapter 9: what was tuned


def sb3_tuning_table(tuning: dict) -> Table:
    """The SB3 PPO tuning record (``book/results/sb3_tuning.json``): every variant's evaluation on
    validation episodes (chapter 9, "What was tuned, and on what")."""
    # a record without the count ran on the figures' budget's evaluation episodes (benchmark_budget)
    episodes = tuning.get("eval_episodes", BUDGETS["paper"].eval_episodes)
    rows = [
        (row["name"], "diverged (NaN policy)", "")
        if row["diverged"]
        else (
            row["name"],
            interval(row["processed_mbit"], row["processed_mbit_ci95"]),
            f"{row['violation_rate']:.3f}",
        )
        for row in tuning["rows"]
    ]
    return Table(
        ("SB3 PPO variant", "processed (Mbit)", "violation rate"),
        rows,
        title=f"SB3 PPO tuning: {tuning['episodes']} episodes, seed {tuning['seed']}, "
        f"mean action on {episodes} validation episodes",
        notes=(f"best: {tuning['best']}",),
    )


# ---------------------------------------- chapter 10: every method at one point


def method_table(
    records: list[dict], methods: tuple[str, ...] = METHODS, scenario: dict | None = None
) -> Table:
    """Processed data, the paper's objective and the violation rate per method at one point (default:
    the paper's scenario), mean and 95% interval over seeds (chapter 10, "The default scenario")."""
    rows = [
        (label(method), *_evaluation_cells(select_records(records, method, scenario))) for method in methods
    ]
    return Table(
        ("method", "seeds", "processed (Mbit)", "objective (Mbit)", "violation rate"),
        rows,
        title=f"test episodes, mean {PM} 95% CI over seeds",
    )


def network_table(records: list[dict], methods: tuple[str, ...], networks: dict[str, dict | None]) -> Table:
    """Per method and per network (``{name: scenario overrides}``, ``None`` the paper's scenario): the
    processed data and the paper's objective per user (a run's means divided by its K), and the
    violation rate, mean and 95% interval over seeds (chapter 10, "A network five times larger")."""
    rows = []
    for method in methods:
        for name, scenario in networks.items():
            runs = select_records(records, method, scenario)
            rows.append(
                (label(method), name, *_evaluation_cells(runs, [r["config"]["num_users"] for r in runs]))
            )
    return Table(
        (
            "method",
            "network",
            "seeds",
            "processed per user (Mbit)",
            "objective per user (Mbit)",
            "violation rate",
        ),
        rows,
        title=f"test episodes, mean {PM} 95% CI over seeds",
    )


def _evaluation_cells(runs: list[dict], divisors: list[float] | None = None) -> tuple[str, ...]:
    """The seeds, processed data, objective (each run's divided by its divisor) and violation rate of runs."""
    if not runs:
        return "0", NOT_MEASURED, "", ""
    divisors = divisors or [1] * len(runs)
    data = [
        mean_interval([r["evaluation"][key] / d for r, d in zip(runs, divisors, strict=True)], digits)
        for key, digits in (("processed_mbit_mean", 1), ("objective_mbit_mean", 1))
    ]
    return str(len(runs)), *data, mean_interval([r["evaluation"]["violation_rate"] for r in runs], 3)


USER_SLOT = ("user_energy", "data")  # violation rates per user-slot
UAV_SLOT = ("uav_energy", "area", "separation")  # per UAV-slot


def violation_type_table(
    records: list[dict], methods: tuple[str, ...], scenario: dict | None = None
) -> Table:
    """Violation rates in percent by constraint, per user-slot and per UAV-slot, mean over seeds, and
    the UAV-slots with idle CPU (cycles allotted beyond the data received: no data lost, so not a
    violation; book: Modelling decisions, 'The violation rate')."""
    rows = []
    for method in methods:
        runs = select_records(records, method, scenario)
        if runs:
            values = [
                100.0 * np.mean([r["evaluation"][f"violation_rate_{c}"] for r in runs])
                for c in USER_SLOT + UAV_SLOT + ("uav_idle_cpu",)
            ]
            rows.append((label(method), str(len(runs)), *(f"{v:.2f}" for v in values)))
    columns = (
        "method",
        "seeds",
        "user energy",
        "user data",
        "UAV energy",
        "UAV area",
        "UAV separation",
        "UAV idle CPU",
    )
    return Table(
        columns,
        rows,
        title="violations (% of user-slots, % of UAV-slots)",
        notes=("UAV idle CPU: UAV-slots whose CPU shares exceed the data received; not a violation",),
    )
