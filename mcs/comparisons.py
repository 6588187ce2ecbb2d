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

from mcs.experiments import LEARNED_METHODS, METHODS
from mcs.plotting import NOT_MEASURED, select_records
from mcs.report import PM, Table, final_mean, label, point_label, sweep_point
from mcs.stats import holm, iqm, paired_contrast, probability_of_improvement_ci, stratified_bootstrap_ci

# the two metrics of every comparison: the book's capped processed data and the paper's objective
METRICS = {"processed_mbit_mean": "processed", "objective_mbit_mean": "objective"}
# chapter 9's final rewards: the mean of a training curve over its last 10% of episodes
REWARD_METRICS = {"user_reward": "user reward", "uav_reward": "UAV reward"}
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
        """Training seed -> the metric of the test evaluation (``split="validation"``: of the validation
        one), or, for a metric of :data:`REWARD_METRICS`, the final reward of the training curve."""
        runs = select_records(records, self.method, self.scenario, self.trainer)
        if metric in REWARD_METRICS:
            return {r["seed"]: final_mean(r, metric) for r in runs if len(r["curves"].get(metric, ()))}
        return {r["seed"]: float(r[split][metric]) for r in runs}


def contrast_claim(text: str, terms: list[tuple[float, Arm]], records: list[dict],
                   metric: str = "processed_mbit_mean", split: str = "evaluation") -> dict:
    """The paired contrast ``sum_i w_i * arm_i`` over the seeds every arm has; the claim is "> 0".

    ``terms``: ``(w_i, arm_i)`` pairs; for each seed ``s`` the contrast is ``c_s = sum_i w_i x_{i,s}``
    and its interval the t-interval of the mean of the ``c_s`` (:func:`mcs.stats.paired_contrast` of
    ``c`` against 0). ``split``: ``"evaluation"`` (the test episodes) or ``"validation"``. Returns a
    row: ``claim``, ``metric``, ``n`` (seeds), and (with at least 2) ``mean``, ``low``, ``high`` (the
    95% interval), ``wins`` (seeds with ``c_s > 0``) and ``p`` (two-sided).
    """
    if metric not in METRICS and metric not in REWARD_METRICS:
        raise ValueError(f"metric must be one of {tuple(METRICS) + tuple(REWARD_METRICS)}, got {metric!r}")
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    if not terms:
        raise ValueError("terms must hold at least one (weight, Arm) pair")
    values = [(float(weight), arm.values(records, metric, split)) for weight, arm in terms]
    seeds = sorted(set.intersection(*(set(by_seed) for _, by_seed in values)))
    row = {"claim": text, "metric": metric, "n": len(seeds)}
    if len(seeds) < 2:
        return row
    contrast = [sum(weight * by_seed[s] for weight, by_seed in values) for s in seeds]
    result = paired_contrast(contrast, np.zeros(len(seeds)))
    return {**row, "mean": result.mean, "low": result.low, "high": result.high, "wins": result.wins,
            "p": result.p_value}


def paired_claim(text: str, a: Arm, b: Arm, records: list[dict], metric: str = "processed_mbit_mean",
                 split: str = "evaluation") -> dict:
    """The paired difference ``a - b`` over the seeds both arms have (:func:`contrast_claim`); the claim
    is "a > b"."""
    return contrast_claim(text, [(1.0, a), (-1.0, b)], records, metric, split)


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


def metric_label(metric: str) -> str:
    """How a metric is named in the tables: ``"processed (Mbit)"``, ``"user reward"``, ..."""
    if metric in METRICS:
        return f"{METRICS[metric]} (Mbit)"
    return REWARD_METRICS[metric]


def comparison_table(rows: list[dict], title: str = "", digits: int = 1) -> Table:
    """The rows of :func:`holm_verdicts`: the contrast with its 95% interval, the wins, the Holm p."""
    body = []
    for row in rows:
        if "mean" not in row:
            body.append((row["claim"], metric_label(row["metric"]), "-", f"0/{row['n']}", "-", row["verdict"]))
            continue
        half = (row["high"] - row["low"]) / 2.0
        holm_p = f"{row['p_holm']:.3f}" if "p_holm" in row else "-"
        body.append((row["claim"], metric_label(row["metric"]), f"{row['mean']:+.{digits}f} {PM} {half:.{digits}f}",
                     f"{row['wins']}/{row['n']}", holm_p, row["verdict"]))
    return Table(("claim", "metric", "contrast", "seeds > 0", "Holm p", "verdict"), body, title=title,
                 notes=(f"contrast: a - b for 'a vs b'; paired by training seed on common episodes; Holm's "
                        f"correction over the "
                        f"{rows[0]['family'] if rows else 0} measured rows of the family, at family-wise "
                        f"level {ALPHA}",),
                 align="llrrrl")


def violation_type_table(records: list[dict], methods: tuple[str, ...], scenario: dict | None = None) -> Table:
    """Violation rates in percent by constraint, per user-slot and per UAV-slot, mean over seeds, and
    the UAV-slots with idle CPU (cycles allotted beyond the data received: no data lost, so not a
    violation; book: Modelling decisions, 'The violation rate')."""
    rows = []
    for method in methods:
        runs = select_records(records, method, scenario)
        if runs:
            values = [100.0 * np.mean([r["evaluation"][f"violation_rate_{c}"] for r in runs])
                      for c in USER_SLOT + UAV_SLOT + ("uav_idle_cpu",)]
            rows.append((label(method), str(len(runs)), *(f"{v:.2f}" for v in values)))
    columns = ("method", "seeds", "user energy", "user data", "UAV energy", "UAV area", "UAV separation",
               "UAV idle CPU")
    return Table(columns, rows, title="violations (% of user-slots, % of UAV-slots)",
                 notes=("UAV idle CPU: UAV-slots whose CPU shares exceed the data received; not a violation",))


def complete_points(records: list[dict], methods: tuple[str, ...], points: list[dict],
                    min_seeds: int = MIN_PAIRS) -> list[dict]:
    """The ``points`` (scenario overrides) at which every method of ``methods`` has at least
    ``min_seeds`` records: those an aggregate over methods and points can use."""
    return [point for point in points
            if all(len(select_records(records, method, point)) >= min_seeds for method in methods)]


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


def aggregate_table(scores: dict[str, np.ndarray], reference: str = "heuristic", reps: int = 2000,
                    title: str = "") -> Table:
    """Interquartile mean of each method's (seeds, points) relative scores with its stratified
    bootstrap 95% interval (:func:`mcs.stats.stratified_bootstrap_ci`)."""
    rows = []
    for method, table in scores.items():
        interval = stratified_bootstrap_ci(table, iqm, reps=reps)
        rows.append((label(method), str(table.shape[0]), str(table.shape[1]),
                     f"{interval.estimate:.3f}", f"[{interval.low:.3f}, {interval.high:.3f}]"))
    return Table(("method", "seeds", "points", f"IQM (x {label(reference)})", "95% interval"), rows, title=title)


def improvement_table(scores: dict[str, np.ndarray], pairs: list[tuple[str, str]], reps: int = 2000,
                      title: str = "") -> Table:
    """The probability that a run of X beats a run of Y at the same point, averaged over the points,
    with its stratified bootstrap 95% interval (:func:`mcs.stats.probability_of_improvement_ci`)."""
    rows = []
    for x, y in pairs:
        interval = probability_of_improvement_ci(scores[x], scores[y], reps=reps)
        rows.append((f"{label(x)} over {label(y)}", f"{interval.estimate:.2f}",
                     f"[{interval.low:.2f}, {interval.high:.2f}]"))
    return Table(("P(X beats Y)", "estimate", "95% interval"), rows, title=title)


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


# --------------------------------------------------------------------------- chapter 10: the sweeps
# the pairs compared at every point of a sweep: the paper's ordering, and CKAN-HAPPO against the
# baselines the paper lacks
SWEEP_PAIRS = (("ckan-happo", "cnn-happo"), ("cnn-happo", "mlp-happo"), ("ckan-happo", "heuristic"),
               ("ckan-happo", "sb3-ppo"))
REPRODUCED, NOT_REPRODUCED, REFUTED = "reproduced", "not reproduced", "refuted"


def sweep_arm(method: str, parameter: str, x) -> Arm:
    """``method`` at the point ``parameter = x`` of a sweep (the default scenario at its default value)."""
    return Arm(method, scenario=sweep_point(parameter, x))


def trend_claims(records: list[dict], parameter: str, values: tuple, methods: tuple[str, ...] = METHODS) -> list[dict]:
    """Per method and metric, "increases" ``P(last) - P(first) > 0`` and "diminishing returns"
    ``(P(x_2) - P(x_1)) - (P(last) - P(before last)) > 0`` (chapter 10, eq. eq-ch10-contrasts), each
    a paired contrast over the training seeds (:func:`contrast_claim`); each row also has ``method``
    and ``kind`` (``"increase"`` or ``"diminishing"``)."""
    if len(values) < 3:
        raise ValueError(f"values must hold at least 3 points of the sweep, got {values!r}")
    first, second, before_last, last = (point_label(parameter, x) for x in (values[0], values[1], values[-2], values[-1]))
    rows = []
    for method in methods:
        arm = {x: sweep_arm(method, parameter, x) for x in (values[0], values[1], values[-2], values[-1])}
        increase = [(1.0, arm[values[-1]]), (-1.0, arm[values[0]])]
        diminishing = [(1.0, arm[values[1]]), (-1.0, arm[values[0]]), (-1.0, arm[values[-1]]), (1.0, arm[values[-2]])]
        for kind, text, terms in (("increase", f"{label(method)}: P({last}) > P({first})", increase),
                                  ("diminishing", f"{label(method)}: gain {first}->{second} > gain "
                                                  f"{before_last}->{last}", diminishing)):
            for metric in METRICS:
                rows.append({**contrast_claim(text, terms, records, metric), "method": method, "kind": kind})
    return rows


def ordering_claims(records: list[dict], parameter: str, values: tuple,
                    pairs: tuple[tuple[str, str], ...] = SWEEP_PAIRS, skip: tuple = ()) -> list[dict]:
    """"a vs b at x" for every pair, point (but those in ``skip``) and metric, paired by training seed;
    each row also has ``a``, ``b``, ``x`` and ``parameter`` (chapter 10)."""
    return [{**paired_claim(f"{label(a)} vs {label(b)} at {point_label(parameter, x)}", sweep_arm(a, parameter, x),
                            sweep_arm(b, parameter, x), records, metric), "a": a, "b": b, "x": x, "parameter": parameter}
            for a, b in pairs for x in values if x not in skip for metric in METRICS]


def overall_verdict(rows: list[dict]) -> tuple[str, str]:
    """A conclusion from its rows of :func:`holm_verdicts` (each the claim "> 0"): ``"reproduced"`` when
    Holm keeps every one as ``"a > b"``, ``"refuted"`` when it keeps one as ``"a < b"``, ``"not yet
    measured"`` while one lacks seeds, else ``"not reproduced"``; and the count of the verdicts."""
    if not rows:
        raise ValueError("rows must hold at least one claim")
    verdicts = [r["verdict"] for r in rows]
    kinds = ("a > b", "no difference shown", "a < b", NOT_MEASURED)
    counts = ", ".join(f"{kind} {verdicts.count(kind)}" for kind in kinds if verdicts.count(kind))
    if "a < b" in verdicts:
        verdict = REFUTED
    elif NOT_MEASURED in verdicts:
        verdict = NOT_MEASURED
    elif all(v == "a > b" for v in verdicts):
        verdict = REPRODUCED
    else:
        verdict = NOT_REPRODUCED
    return verdict, f"{len(rows)}: {counts}"


def conclusions_table(trends: dict[str, list[dict]], orderings: list[dict],
                      methods: tuple[str, ...] = LEARNED_METHODS) -> Table:
    """The paper's three conclusions for ``methods`` (its HAPPO variants), and CKAN-HAPPO against the
    baselines, each judged by :func:`overall_verdict` per metric. ``trends``: the Holm-judged rows of
    :func:`trend_claims` per conclusion name; ``orderings``: those of :func:`ordering_claims` of both
    sweeps (the default point once)."""
    groups = []
    for name, rows in trends.items():
        for kind, words in (("increase", "increase"), ("diminishing", "diminishing gain")):
            groups.append((f"{name}, {words}", [r for r in rows if r["kind"] == kind and r["method"] in methods]))
    paper = [("ckan-happo", "cnn-happo"), ("cnn-happo", "mlp-happo")]
    groups.append(("CKAN > CNN > MLP at every point",
                   [r for r in orderings if (r["a"], r["b"]) in paper]))
    groups.append(("(not the paper's) CKAN-HAPPO above the heuristic and SB3 PPO at every point",
                   [r for r in orderings if r["b"] in ("heuristic", "sb3-ppo")]))
    body = []
    for name, rows in groups:
        cells = []
        for metric in METRICS:
            cells += list(overall_verdict([r for r in rows if r["metric"] == metric]))
        body.append((name, *cells))
    return Table(("conclusion", "processed", "rows", "objective", "rows"), body, align="lllll",
                 notes=("rows: how many contrasts, and Holm's verdicts on them",))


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
