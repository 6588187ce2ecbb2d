"""Paired contrasts of methods over training seeds, and Holm's verdicts on a family of them.

Every method at a scenario point is scored on the same test episodes, and the runs of two methods
with the same training seed form a pair (book: Modelling decisions, 'Training, validation and test
seeds'), so a comparison is a paired contrast over the seeds both have
(:func:`mcs.analysis.stats.paired_contrast`). An :class:`Arm` is one side (a method with its overrides); a
claim is a contrast row, a family of rows gets Holm's correction (:func:`holm_verdicts`) and is shown by
:func:`comparison_table`. The statistics are :mod:`mcs.analysis.stats`'; this module selects the records and
formats the tables.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mcs.analysis.stats import holm, paired_contrast
from mcs.experiments.methods import label
from mcs.reports.plotting import METRIC_NAMES, NOT_MEASURED, select_records
from mcs.reports.report import final_mean
from mcs.reports.table import PM, Table

#: the two metrics of every comparison, by their names in the tables (the book's capped processed data
#: and the paper's objective)
METRICS = {metric: name for metric, (name, _) in METRIC_NAMES.items()}
#: chapter 9's final rewards, the mean of a training curve over its last 10% of episodes
REWARD_METRICS = {"user_reward": "user reward", "uav_reward": "UAV reward"}
SPLITS = ("evaluation", "validation")  # the test episodes, the validation episodes
ALPHA = 0.05  # family-wise error rate of Holm's correction
MIN_PAIRS = 5  # the seeds of the design: no verdict from fewer pairs


@dataclass(frozen=True)
class Arm:
    """One side of a comparison: a method with its scenario and trainer overrides (None: defaults)."""

    method: str
    scenario: dict | None = None
    trainer: dict | None = None

    def values(self, records: list[dict], metric: str, split: str = "evaluation") -> dict[int, float]:
        """Training seed -> the metric of the test evaluation (``split="validation"``: of the validation
        one), or, for a metric of :data:`~mcs.reports.contrasts.REWARD_METRICS`, the final reward of the
        training curve."""
        runs = select_records(records, self.method, self.scenario, self.trainer)
        if metric in REWARD_METRICS:
            return {r["seed"]: final_mean(r, metric) for r in runs if len(r["curves"].get(metric, ()))}
        return {r["seed"]: float(r[split][metric]) for r in runs}


def contrast_claim(
    text: str,
    terms: list[tuple[float, Arm]],
    records: list[dict],
    metric: str = "processed_mbit_mean",
    split: str = "evaluation",
) -> dict:
    """The paired contrast ``sum_i w_i * arm_i`` over the seeds every arm has; the claim is "> 0".

    ``terms``: ``(w_i, arm_i)`` pairs; for each seed ``s`` the contrast is ``c_s = sum_i w_i x_{i,s}``
    and its interval the t-interval of the mean of the ``c_s`` (:func:`mcs.analysis.stats.paired_contrast` of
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
    return {
        **row,
        "mean": result.mean,
        "low": result.low,
        "high": result.high,
        "wins": result.wins,
        "p": result.p_value,
    }


def paired_claim(
    text: str,
    a: Arm,
    b: Arm,
    records: list[dict],
    metric: str = "processed_mbit_mean",
    split: str = "evaluation",
) -> dict:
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


def kept_claims(rows: list[dict], digits: int = 1) -> str:
    """What Holm's correction keeps of the rows of :func:`holm_verdicts`, per metric: how many of the
    measured claims it keeps, and each kept claim with its contrast and 95% interval (``digits``)."""
    decided = ("a > b", "a < b")
    lines = []
    for metric in dict.fromkeys(row["metric"] for row in rows):
        of_metric = [row for row in rows if row["metric"] == metric]
        kept = [row for row in of_metric if row["verdict"] in decided]
        measured = sum(row["verdict"] != NOT_MEASURED for row in of_metric)
        lines.append(f"{metric_label(metric)}: {len(kept)} of {measured} measured claims kept")
        lines += [
            f"  {row['claim']}: {row['verdict']}, {row['mean']:+.{digits}f} "
            f"[{row['low']:+.{digits}f}, {row['high']:+.{digits}f}]"
            for row in kept
        ]
    return "\n".join(lines)


def comparison_table(rows: list[dict], title: str = "", digits: int = 1) -> Table:
    """The rows of :func:`holm_verdicts`: the contrast with its 95% interval, the wins, the Holm p."""
    body = []
    for row in rows:
        if "mean" not in row:
            body.append(
                (row["claim"], metric_label(row["metric"]), "-", f"0/{row['n']}", "-", row["verdict"])
            )
            continue
        half = (row["high"] - row["low"]) / 2.0
        holm_p = f"{row['p_holm']:.3f}" if "p_holm" in row else "-"
        body.append(
            (
                row["claim"],
                metric_label(row["metric"]),
                f"{row['mean']:+.{digits}f} {PM} {half:.{digits}f}",
                f"{row['wins']}/{row['n']}",
                holm_p,
                row["verdict"],
            )
        )
    return Table(
        ("claim", "metric", "contrast", "seeds > 0", "Holm p", "verdict"),
        body,
        title=title,
        notes=(
            f"contrast: a - b for 'a vs b'; paired by training seed on common episodes; Holm's "
            f"correction over the "
            f"{rows[0]['family'] if rows else 0} measured rows of the family, at family-wise "
            f"level {ALPHA}",
        ),
        align="llrrrl",
    )


# --------------------------------------------------------------------------- families of claims


def claims(records: list[dict], pairs: list[tuple[str, Arm, Arm]], split: str = "evaluation") -> list[dict]:
    """Every ``(text, a, b)`` under both metrics (:data:`~mcs.reports.contrasts.METRICS`), in that order: one
    family."""
    return [paired_claim(text, a, b, records, metric, split) for text, a, b in pairs for metric in METRICS]


def ablation_pairs(ablations: dict[str, dict], reference: str = "ckan-happo") -> list[tuple[str, Arm, Arm]]:
    """Each trainer override of ``ablations`` (name -> HAPPOConfig overrides) against the default trainer."""
    return [
        (f"{name} vs default", Arm(reference, trainer=overrides), Arm(reference))
        for name, overrides in ablations.items()
    ]


def scenario_pairs(methods: tuple[str, ...], scenario: dict, name: str) -> list[tuple[str, Arm, Arm]]:
    """Each method at the scenario overrides ``scenario`` (called ``name``) against itself at the paper's
    scenario, same seeds (chapter 10: the compact state against the paper's state)."""
    return [(f"{label(m)}: {name} vs default", Arm(m, scenario=scenario), Arm(m)) for m in methods]


def parameter_table(records: list[dict], arms: dict[str, Arm]) -> Table:
    """The trained actors' parameters of each arm (from the stored policies' entries), per agent group."""
    rows = []
    for name, arm in arms.items():
        runs = select_records(records, arm.method, arm.scenario, arm.trainer)
        counts = runs[0]["policy"].get("parameters") if runs else None
        if counts:
            rows.append(
                (
                    name,
                    *(f"{counts.get(group, 0):,}" for group in ("user", "uav")),
                    f"{sum(counts.values()):,}",
                )
            )
    return Table(
        ("configuration", "users' actors", "UAVs' actors", "all actors"),
        rows,
        title="trained actor parameters (all networks of a group)",
    )
