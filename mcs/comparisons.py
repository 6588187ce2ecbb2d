"""Paired comparisons of methods from result records: the contrasts, Holm's correction over a
family of claims, aggregate scores in the style of Agarwal et al. (2021), the violations per agent
type, and how far each method is from the upper bound and the oracles
(book: Modelling decisions, 'Figures and intervals').

Every method at a scenario point is scored on the same test episodes, and the runs of two methods
with the same training seed form a pair (book: Modelling decisions, 'Training, validation and test
seeds'), so a comparison is a paired contrast over the seeds both have (:func:`mcs.stats.paired_contrast`).
The statistics are :mod:`mcs.stats`'; this module selects the records and formats the tables.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from mcs.plotting import NOT_MEASURED, select_records
from mcs.report import PM, Table, label
from mcs.stats import holm, iqm, paired_contrast, probability_of_improvement_ci, stratified_bootstrap_ci

# the two metrics of every comparison: the book's capped processed data and the paper's objective
METRICS = {"processed_mbit_mean": "processed", "objective_mbit_mean": "objective"}
SPLITS = ("evaluation", "validation")  # the test episodes, the validation episodes
ALPHA = 0.05  # family-wise error rate of Holm's correction
MIN_PAIRS = 5  # the seeds of the design: no verdict from fewer pairs
USER_SLOT = ("user_energy", "data")  # violation rates per user-slot
UAV_SLOT = ("uav_energy", "area", "separation")  # per UAV-slot


@dataclass(frozen=True)
class Arm:
    """One side of a comparison: a method with its scenario and trainer overrides (None: defaults)."""

    method: str
    scenario: dict | None = None
    trainer: dict | None = None

    def values(self, records: list[dict], metric: str, split: str = "evaluation") -> dict[int, float]:
        """Training seed -> the metric of the test evaluation (``split="validation"``: of the validation one)."""
        return {r["seed"]: float(r[split][metric])
                for r in select_records(records, self.method, self.scenario, self.trainer)}


def paired_claim(text: str, a: Arm, b: Arm, records: list[dict], metric: str = "processed_mbit_mean",
                 split: str = "evaluation") -> dict:
    """The paired contrast ``a - b`` of ``metric`` over the seeds both arms have; the claim is "a > b".

    ``split``: ``"evaluation"`` (the test episodes) or ``"validation"``. Returns a row: ``claim``,
    ``metric``, ``n`` (pairs), and (with at least 2 pairs) ``mean``, ``low``, ``high`` (the 95%
    t-interval), ``wins`` (pairs with a > b) and ``p`` (two-sided).
    """
    if metric not in METRICS:
        raise ValueError(f"metric must be one of {tuple(METRICS)}, got {metric!r}")
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    left, right = a.values(records, metric, split), b.values(records, metric, split)
    seeds = sorted(set(left) & set(right))
    row = {"claim": text, "metric": metric, "n": len(seeds)}
    if len(seeds) < 2:
        return row
    result = paired_contrast([left[s] for s in seeds], [right[s] for s in seeds])
    return {**row, "mean": result.mean, "low": result.low, "high": result.high, "wins": result.wins,
            "p": result.p_value}


def holm_verdicts(rows: list[dict], alpha: float = ALPHA, min_pairs: int = MIN_PAIRS) -> list[dict]:
    """The rows with ``p_holm`` (Holm-adjusted over the whole family: every measured row), ``family``
    (how many rows that is) and a
    ``verdict``: ``"a > b"`` or ``"a < b"`` where Holm rejects "no difference" at ``alpha``, ``"no
    difference shown"`` where it does not, ``"not yet measured"`` below ``min_pairs`` pairs (its contrast
    is still printed, but no verdict is drawn from fewer seeds than the design has)."""
    measured = [i for i, row in enumerate(rows) if "p" in row and row["n"] >= min_pairs]
    out = [dict(row, verdict=NOT_MEASURED) for row in rows]
    if measured:
        result = holm([rows[i]["p"] for i in measured], alpha)
        for i, adjusted, reject in zip(measured, result.adjusted, result.reject, strict=True):
            sign = "a > b" if out[i]["mean"] > 0 else "a < b"
            out[i].update(p_holm=float(adjusted), verdict=sign if reject else "no difference shown")
    for row in out:
        row["family"] = len(measured)  # the rows the correction was taken over
    return out


def comparison_table(rows: list[dict], title: str = "", digits: int = 1) -> Table:
    """The rows of :func:`holm_verdicts`: the difference with its 95% interval, the wins, the Holm p."""
    body = []
    for row in rows:
        if "mean" not in row:
            body.append((row["claim"], METRICS[row["metric"]], "-", f"0/{row['n']}", "-", row["verdict"]))
            continue
        half = (row["high"] - row["low"]) / 2.0
        holm_p = f"{row['p_holm']:.3f}" if "p_holm" in row else "-"
        body.append((row["claim"], METRICS[row["metric"]], f"{row['mean']:+.{digits}f} {PM} {half:.{digits}f}",
                     f"{row['wins']}/{row['n']}", holm_p, row["verdict"]))
    return Table(("claim (a vs b)", "metric", "a - b (Mbit)", "a wins", "Holm p", "verdict"), body, title=title,
                 notes=(f"paired by training seed on common episodes; Holm's correction over the "
                        f"{rows[0]['family'] if rows else 0} measured rows of the family, at family-wise "
                        f"level {ALPHA}",),
                 align="llrrrl")


def violation_type_table(records: list[dict], methods: tuple[str, ...], scenario: dict | None = None) -> Table:
    """Violation rates in percent by constraint, per user-slot and per UAV-slot, mean over seeds."""
    rows = []
    for method in methods:
        runs = select_records(records, method, scenario)
        if runs:
            values = [100.0 * np.mean([r["evaluation"][f"violation_rate_{c}"] for r in runs]) for c in USER_SLOT + UAV_SLOT]
            rows.append((label(method), str(len(runs)), *(f"{v:.2f}" for v in values)))
    columns = ("method", "seeds", "user energy", "user data", "UAV energy", "UAV area", "UAV separation")
    return Table(columns, rows, title="violations (% of user-slots, % of UAV-slots)")


def relative_scores(records: list[dict], methods: tuple[str, ...], points: list[dict],
                    metric: str = "processed_mbit_mean", reference: str = "heuristic") -> dict[str, np.ndarray]:
    """Per method a (seeds, points) array of ``metric`` divided by the ``reference`` method's mean at the
    same point; only the seeds every method has at every point."""
    seeds = None
    for method in methods:
        for point in points:
            have = {r["seed"] for r in select_records(records, method, point)}
            seeds = have if seeds is None else seeds & have
    seeds = sorted(seeds or ())
    if not seeds:
        raise ValueError("no seed is common to every method at every point")
    scale = []
    for point in points:
        base = [float(r["evaluation"][metric]) for r in select_records(records, reference, point)]
        if not base:
            raise ValueError(f"no {reference} record at the point {point}")
        scale.append(np.mean(base))
    out = {}
    for method in methods:
        table = np.empty((len(seeds), len(points)))
        for j, point in enumerate(points):
            by_seed = {r["seed"]: float(r["evaluation"][metric]) for r in select_records(records, method, point)}
            table[:, j] = [by_seed[s] / scale[j] for s in seeds]
        out[method] = table
    return out


def aggregate_table(scores: dict[str, np.ndarray], reference: str = "heuristic", reps: int = 2000) -> Table:
    """Interquartile mean of each method's (seeds, points) relative scores with its stratified
    bootstrap 95% interval (:func:`mcs.stats.stratified_bootstrap_ci`)."""
    rows = []
    for method, table in scores.items():
        interval = stratified_bootstrap_ci(table, iqm, reps=reps)
        rows.append((label(method), str(table.shape[0]), str(table.shape[1]),
                     f"{interval.estimate:.3f}", f"[{interval.low:.3f}, {interval.high:.3f}]"))
    return Table(("method", "seeds", "points", f"IQM (x {label(reference)})", "95% interval"), rows)


def improvement_table(scores: dict[str, np.ndarray], pairs: list[tuple[str, str]], reps: int = 2000) -> Table:
    """The probability that a run of X beats a run of Y at the same point, averaged over the points,
    with its stratified bootstrap 95% interval (:func:`mcs.stats.probability_of_improvement_ci`)."""
    rows = []
    for x, y in pairs:
        interval = probability_of_improvement_ci(scores[x], scores[y], reps=reps)
        rows.append((f"{label(x)} over {label(y)}", f"{interval.estimate:.2f}",
                     f"[{interval.low:.2f}, {interval.high:.2f}]"))
    return Table(("P(X beats Y)", "estimate", "95% interval"), rows)


def optimality_table(records: list[dict], methods: tuple[str, ...]) -> Table:
    """Every method at the default scenario as a percentage of the upper bound and of each oracle
    (the oracles on the heuristic's UAV trajectories, and on the method's own where they were run):
    the ratio of the mean processed data over the test episodes, mean over seeds."""
    (bound,) = [r for r in select_records(records, "upper-bound")] or [None]
    oracle_runs = select_records(records, "oracles")
    if bound is None or not oracle_runs:
        raise ValueError("the default point needs its upper-bound record and its oracles records")
    bound_mean = float(np.mean(bound["bound"]["bound_mbit_episodes"]))

    def oracle_mean(source: str, rule: str, seed: int | None = None) -> float | None:
        runs = [r for r in oracle_runs if seed is None or r["seed"] == seed]
        values = [r["oracles"][source][rule]["processed_mbit_mean"] for r in runs if source in r["oracles"]]
        return float(np.mean(values)) if values else None

    rows = []
    for method in methods:
        runs = select_records(records, method)
        if not runs:
            continue
        processed = [float(r["evaluation"]["processed_mbit_mean"]) for r in runs]
        cells = [f"{np.mean(processed):.1f}", f"{100 * np.mean(processed) / bound_mean:.1f}"]
        for rule in ("fixed", "observed", "full"):
            cells.append(f"{100 * np.mean(processed) / oracle_mean('heuristic', rule):.1f}")
        own = [oracle_mean(method, "full", r["seed"]) for r in runs]
        cells.append("-" if None in own else
                     f"{100 * np.mean([p / o for p, o in zip(processed, own, strict=True)]):.1f}")
        rows.append((label(method), str(len(runs)), *cells))
    return Table(("method", "seeds", "Mbit", "% bound", "% fixed*", "% observed*", "% full*", "% own full"), rows,
                 notes=(f"upper bound {bound_mean:.1f} Mbit per episode; * the oracles on the heuristic's "
                        "UAV trajectories; own full: full information on the method's own UAV trajectories",))


# --------------------------------------------------------------------------- chapter 11's families of claims
def claims(records: list[dict], pairs: list[tuple[str, Arm, Arm]], split: str = "evaluation") -> list[dict]:
    """Every ``(text, a, b)`` under both metrics (:data:`METRICS`), in that order: one family."""
    return [paired_claim(text, a, b, records, metric, split) for text, a, b in pairs for metric in METRICS]


def ablation_pairs(ablations: dict[str, dict], reference: str = "ckan-happo") -> list[tuple[str, Arm, Arm]]:
    """Each trainer override of ``ablations`` (name -> HAPPOConfig overrides) against the default trainer."""
    return [(f"{name} vs default", Arm(reference, trainer=overrides), Arm(reference)) for name, overrides in ablations.items()]


def bound_check(records: list[dict]) -> dict:
    """Every test episode of every evaluated record against its point's upper bound: ``episodes``
    compared, ``exceeded`` (how many lie above it) and ``largest_ratio`` (processed / bound)."""
    def point(record):
        return json.dumps(record["config"], sort_keys=True)

    bounds = {point(r): r["bound"]["bound_mbit_episodes"] for r in records if r["method"] == "upper-bound"}
    compared, exceeded, largest = 0, 0, 0.0
    for record in records:
        if "evaluation" not in record or point(record) not in bounds:
            continue
        for value, bound in zip(record["evaluation"]["processed_mbit_episodes"], bounds[point(record)], strict=True):
            compared += 1
            exceeded += value > bound
            largest = max(largest, value / bound)
    return {"points": len(bounds), "episodes": compared, "exceeded": exceeded, "largest_ratio": largest}


def oracle_table(records: list[dict]) -> Table:
    """Per source policy at the default scenario: its own processed data and the three rules on its UAV
    trajectories (mean over seeds of the test-episode means), and full information as a multiple of it."""
    runs = select_records(records, "oracles")
    rows = []
    sources = list(runs[0]["oracles"]) if runs else []
    for source in sources:
        own = {r["seed"]: float(r["evaluation"]["processed_mbit_mean"]) for r in select_records(records, source)}
        seeds = [r["seed"] for r in runs if r["seed"] in own]
        rule = {name: np.mean([r["oracles"][source][name]["processed_mbit_mean"] for r in runs if r["seed"] in own])
                for name in ("fixed", "observed", "full")}
        mine = np.mean([own[s] for s in seeds])
        rows.append((label(source), str(len(seeds)), f"{mine:.1f}", f"{rule['fixed']:.1f}", f"{rule['observed']:.1f}",
                     f"{rule['full']:.1f}", f"{rule['full'] / mine:.3f}"))
    return Table(("UAV trajectories of", "seeds", "policy itself", "fixed", "observed", "full", "full / itself"), rows,
                 title="the oracles' rules on each policy's UAV trajectories (Mbit per episode, test episodes)",
                 notes=("nearest-UAV association and equal splits in every rule; fixed and observed fitted on "
                        "the validation episodes",))


def parameter_table(records: list[dict], arms: dict[str, Arm]) -> Table:
    """The trained actors' parameters of each arm (from the stored policies' entries), per agent group."""
    rows = []
    for name, arm in arms.items():
        runs = select_records(records, arm.method, arm.scenario, arm.trainer)
        counts = runs[0]["policy"].get("parameters") if runs else None
        if counts:
            rows.append((name, *(f"{counts.get(group, 0):,}" for group in ("user", "uav")),
                         f"{sum(counts.values()):,}"))
    return Table(("configuration", "users' actors", "UAVs' actors", "all actors"), rows,
                 title="trained actor parameters (all networks of a group)")
