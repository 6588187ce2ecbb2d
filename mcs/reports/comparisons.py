"""Comparisons of methods from result records, in one namespace for the results chapters: the paired
contrasts and Holm's verdicts (:mod:`mcs.reports.contrasts`), chapter 10's claims, conclusions and aggregates
over the sweeps' points (:mod:`mcs.reports.sweep_comparisons`), chapter 11's distance from the upper bound
and the oracles (:mod:`mcs.reports.optimality`), and the violations per constraint (:mod:`mcs.reports.report`)
(book: Modelling decisions, 'Figures and intervals').

The chapters call every name as ``comparisons.X``; the code of each lives in the module named above.
"""

from mcs.analysis.stats import (  # the contrasts' statistics, importable from here as before
    holm,
    paired_contrast,
)
from mcs.reports.contrasts import (
    ALPHA,
    METRICS,
    MIN_PAIRS,
    REWARD_METRICS,
    SPLITS,
    Arm,
    ablation_pairs,
    claims,
    comparison_table,
    contrast_claim,
    holm_verdicts,
    kept_claims,
    metric_label,
    paired_claim,
    parameter_table,
    scenario_pairs,
)
from mcs.reports.optimality import bound_check, optimality_table, oracle_table
from mcs.reports.report import UAV_SLOT, USER_SLOT, violation_type_table
from mcs.reports.sweep_comparisons import (
    NOT_REPRODUCED,
    REFUTED,
    REPRODUCED,
    SWEEP_PAIRS,
    aggregate_table,
    complete_points,
    conclusions_table,
    improvement_table,
    network_claims,
    ordering_claims,
    overall_verdict,
    relative_scores,
    sweep_arm,
    sweep_claims,
    trend_claims,
)

__all__ = [
    "ALPHA",
    "METRICS",
    "MIN_PAIRS",
    "NOT_REPRODUCED",
    "REFUTED",
    "REPRODUCED",
    "REWARD_METRICS",
    "SPLITS",
    "SWEEP_PAIRS",
    "UAV_SLOT",
    "USER_SLOT",
    "Arm",
    "ablation_pairs",
    "aggregate_table",
    "bound_check",
    "claims",
    "comparison_table",
    "complete_points",
    "conclusions_table",
    "contrast_claim",
    "holm",
    "holm_verdicts",
    "improvement_table",
    "kept_claims",
    "metric_label",
    "network_claims",
    "optimality_table",
    "oracle_table",
    "ordering_claims",
    "overall_verdict",
    "paired_claim",
    "paired_contrast",
    "parameter_table",
    "relative_scores",
    "scenario_pairs",
    "sweep_arm",
    "sweep_claims",
    "trend_claims",
    "violation_type_table",
]
