"""Chapter 10's comparisons over the points of the paper's sweeps: the trend and ordering claims at
the points, the verdict on each of the paper's conclusions, and aggregate scores over the points; and
the claims of its study of a larger network.

The claims are paired contrasts (:mod:`mcs.reports.contrasts`); the aggregates are in the style of Agarwal et
al. (2021): the interquartile mean of scores relative to a reference method, and the probability of
improvement, each with a stratified bootstrap interval (:mod:`mcs.analysis.stats`).
"""

from __future__ import annotations

import numpy as np

from mcs.analysis.stats import iqm, probability_of_improvement_ci, stratified_bootstrap_ci
from mcs.experiments import LEARNED_METHODS, METHODS
from mcs.experiments.methods import label
from mcs.model.config import ScenarioConfig
from mcs.reports.contrasts import METRICS, MIN_PAIRS, Arm, contrast_claim, holm_verdicts, paired_claim
from mcs.reports.plotting import NOT_MEASURED, select_records
from mcs.reports.sweep_tables import point_label, sweep_point
from mcs.reports.table import Table

# the pairs compared at every point of a sweep: the paper's ordering, and CKAN-HAPPO against the
# baselines the paper lacks
SWEEP_PAIRS = (
    ("ckan-happo", "cnn-happo"),
    ("cnn-happo", "mlp-happo"),
    ("ckan-happo", "heuristic"),
    ("ckan-happo", "sb3-ppo"),
)
REPRODUCED, NOT_REPRODUCED, REFUTED = "reproduced", "not reproduced", "refuted"


def sweep_arm(method: str, parameter: str, x) -> Arm:
    """``method`` at the point ``parameter = x`` of a sweep (the default scenario at its default value)."""
    return Arm(method, scenario=sweep_point(parameter, x))


def trend_claims(
    records: list[dict], parameter: str, values: tuple, methods: tuple[str, ...] = METHODS
) -> list[dict]:
    """Per method and metric, "increases" ``P(last) - P(first) > 0`` and "diminishing returns"
    ``(P(x_2) - P(x_1)) - (P(last) - P(before last)) > 0`` (chapter 10, eq. eq-ch10-contrasts), each
    a paired contrast over the training seeds (:func:`~mcs.reports.contrasts.contrast_claim`); each row also
    has ``method`` and ``kind`` (``"increase"`` or ``"diminishing"``)."""
    if len(values) < 3:
        raise ValueError(f"values must hold at least 3 points of the sweep, got {values!r}")
    first, second, before_last, last = (
        point_label(parameter, x) for x in (values[0], values[1], values[-2], values[-1])
    )
    rows = []
    for method in methods:
        arm = {x: sweep_arm(method, parameter, x) for x in (values[0], values[1], values[-2], values[-1])}
        increase = [(1.0, arm[values[-1]]), (-1.0, arm[values[0]])]
        diminishing = [
            (1.0, arm[values[1]]),
            (-1.0, arm[values[0]]),
            (-1.0, arm[values[-1]]),
            (1.0, arm[values[-2]]),
        ]
        for kind, text, terms in (
            ("increase", f"{label(method)}: P({last}) > P({first})", increase),
            (
                "diminishing",
                f"{label(method)}: gain {first}->{second} > gain {before_last}->{last}",
                diminishing,
            ),
        ):
            for metric in METRICS:
                rows.append({**contrast_claim(text, terms, records, metric), "method": method, "kind": kind})
    return rows


def ordering_claims(
    records: list[dict],
    parameter: str,
    values: tuple,
    pairs: tuple[tuple[str, str], ...] = SWEEP_PAIRS,
    skip: tuple = (),
) -> list[dict]:
    """ "a vs b at x" for every pair, point (but those in ``skip``) and metric, paired by training seed;
    each row also has ``a``, ``b``, ``x`` and ``parameter`` (chapter 10)."""
    return [
        {
            **paired_claim(
                f"{label(a)} vs {label(b)} at {point_label(parameter, x)}",
                sweep_arm(a, parameter, x),
                sweep_arm(b, parameter, x),
                records,
                metric,
            ),
            "a": a,
            "b": b,
            "x": x,
            "parameter": parameter,
        }
        for a, b in pairs
        for x in values
        if x not in skip
        for metric in METRICS
    ]


def sweep_claims(
    records: list[dict], fig5_num_uavs: tuple, fig6_uav_cpu_hz: tuple, default_cpu_hz: float
) -> dict[str, list[dict]]:
    """Chapter 10's family of claims, judged together by Holm's correction
    (:func:`~mcs.reports.contrasts.holm_verdicts`): the trends and the orderings of the paper's Fig. 5
    (``num_uavs``) and Fig. 6 (``uav_cpu_hz``), keyed ``"fig5_trends"``, ``"fig6_trends"``, ``"fig5_order"``
    and ``"fig6_order"``. Fig. 6's orderings skip ``default_cpu_hz``, whose runs are Fig. 5's default point
    (compared there)."""
    groups = {
        "fig5_trends": trend_claims(records, "num_uavs", fig5_num_uavs),
        "fig6_trends": trend_claims(records, "uav_cpu_hz", fig6_uav_cpu_hz),
        "fig5_order": ordering_claims(records, "num_uavs", fig5_num_uavs),
        "fig6_order": ordering_claims(records, "uav_cpu_hz", fig6_uav_cpu_hz, skip=(default_cpu_hz,)),
    }
    judged = iter(holm_verdicts([row for rows in groups.values() for row in rows]))
    return {name: [next(judged) for _ in rows] for name, rows in groups.items()}


def network_claims(
    records: list[dict],
    points: dict[str, dict],
    methods: tuple[str, ...] = LEARNED_METHODS,
    reference: str = "heuristic",
) -> list[dict]:
    """The claims of chapter 10's study of a larger network, per user (a run's score divided by its K),
    per metric, each a paired contrast over the training seeds; ``points``: ``{name: scenario overrides}``
    of the smaller and the larger network, in that order (:func:`mcs.experiments.large_study_points
    <mcs.experiments.jobs.large_study_points>`). Rows have ``kind``: ``"lead"``, each method against
    ``reference`` at the larger network; ``"growth"``, that lead minus the same lead at the smaller network
    (does the advantage grow with the network?); ``"order"``, the paper's ordering at the larger network."""
    if len(points) != 2:
        raise ValueError(f"points must name the smaller and the larger network, got {list(points)}")
    small, large = points

    def per_user(a, b, name, sign=1.0):
        """The terms of ``sign * (a - b) / K`` at the point ``name``."""
        w = sign / ScenarioConfig(**points[name]).num_users
        return [(w, Arm(a, scenario=points[name])), (-w, Arm(b, scenario=points[name]))]

    groups = []
    for method in methods:
        groups.append(
            (
                "lead",
                f"{label(method)} vs {label(reference)} at {large}, per user",
                per_user(method, reference, large),
            )
        )
        groups.append(
            (
                "growth",
                f"{label(method)}'s lead over {label(reference)} per user, {large} minus {small}",
                per_user(method, reference, large) + per_user(method, reference, small, sign=-1.0),
            )
        )
    for a, b in SWEEP_PAIRS[:2]:  # the paper's CKAN > CNN > MLP
        if a in methods and b in methods:
            groups.append(("order", f"{label(a)} vs {label(b)} at {large}, per user", per_user(a, b, large)))
    return [
        {**contrast_claim(text, terms, records, metric), "kind": kind}
        for kind, text, terms in groups
        for metric in METRICS
    ]


def overall_verdict(rows: list[dict]) -> tuple[str, str]:
    """A conclusion from its rows of :func:`~mcs.reports.contrasts.holm_verdicts` (each the claim "> 0"):
    ``"reproduced"`` when Holm keeps every one as ``"a > b"``, ``"refuted"`` when it keeps one as ``"a < b"``,
    ``"not yet measured"`` while one lacks seeds, else ``"not reproduced"``; and the count of the verdicts."""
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


def conclusions_table(
    trends: dict[str, list[dict]], orderings: list[dict], methods: tuple[str, ...] = LEARNED_METHODS
) -> Table:
    """The paper's three conclusions for ``methods`` (its HAPPO variants), and CKAN-HAPPO against the
    baselines, each judged by :func:`overall_verdict` per metric. ``trends``: the Holm-judged rows of
    :func:`trend_claims` per conclusion name; ``orderings``: those of :func:`ordering_claims` of both
    sweeps (the default point once)."""
    groups = []
    for name, rows in trends.items():
        for kind, words in (("increase", "increase"), ("diminishing", "diminishing gain")):
            groups.append(
                (f"{name}, {words}", [r for r in rows if r["kind"] == kind and r["method"] in methods])
            )
    paper = [("ckan-happo", "cnn-happo"), ("cnn-happo", "mlp-happo")]
    groups.append(("CKAN > CNN > MLP at every point", [r for r in orderings if (r["a"], r["b"]) in paper]))
    groups.append(
        (
            "(not the paper's) CKAN-HAPPO above the heuristic and SB3 PPO at every point",
            [r for r in orderings if r["b"] in ("heuristic", "sb3-ppo")],
        )
    )
    body = []
    for name, rows in groups:
        cells = []
        for metric in METRICS:
            cells += list(overall_verdict([r for r in rows if r["metric"] == metric]))
        body.append((name, *cells))
    columns = ("conclusion", *(column for name in METRICS.values() for column in (name, "rows")))
    return Table(
        columns, body, align="lllll", notes=("rows: how many contrasts, and Holm's verdicts on them",)
    )


# --------------------------------------------------------------------------- aggregates over the points


def complete_points(
    records: list[dict], methods: tuple[str, ...], points: list[dict], min_seeds: int = MIN_PAIRS
) -> list[dict]:
    """The ``points`` (scenario overrides) at which every method of ``methods`` has at least
    ``min_seeds`` records: those an aggregate over methods and points can use."""
    return [
        point
        for point in points
        if all(len(select_records(records, method, point)) >= min_seeds for method in methods)
    ]


def relative_scores(
    records: list[dict],
    methods: tuple[str, ...],
    points: list[dict],
    metric: str = "processed_mbit_mean",
    reference: str = "heuristic",
) -> dict[str, np.ndarray]:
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
            by_seed = {
                r["seed"]: float(r["evaluation"][metric]) for r in select_records(records, method, point)
            }
            table[:, j] = [by_seed[s] / scale[j] for s in seeds]
        out[method] = table
    return out


def aggregate_table(
    scores: dict[str, np.ndarray], reference: str = "heuristic", reps: int = 2000, title: str = ""
) -> Table:
    """Interquartile mean of each method's (seeds, points) relative scores with its stratified
    bootstrap 95% interval (:func:`mcs.analysis.stats.stratified_bootstrap_ci`)."""
    rows = []
    for method, table in scores.items():
        interval = stratified_bootstrap_ci(table, iqm, reps=reps)
        rows.append(
            (
                label(method),
                str(table.shape[0]),
                str(table.shape[1]),
                f"{interval.estimate:.3f}",
                f"[{interval.low:.3f}, {interval.high:.3f}]",
            )
        )
    return Table(
        ("method", "seeds", "points", f"IQM (x {label(reference)})", "95% interval"), rows, title=title
    )


def improvement_table(
    scores: dict[str, np.ndarray], pairs: list[tuple[str, str]], reps: int = 2000, title: str = ""
) -> Table:
    """The probability that a run of X beats a run of Y at the same point, averaged over the points,
    with its stratified bootstrap 95% interval (:func:`mcs.analysis.stats.probability_of_improvement_ci`)."""
    rows = []
    for x, y in pairs:
        interval = probability_of_improvement_ci(scores[x], scores[y], reps=reps)
        rows.append(
            (
                f"{label(x)} over {label(y)}",
                f"{interval.estimate:.2f}",
                f"[{interval.low:.2f}, {interval.high:.2f}]",
            )
        )
    return Table(("P(X beats Y)", "estimate", "95% interval"), rows, title=title)
