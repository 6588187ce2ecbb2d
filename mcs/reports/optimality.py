"""How far each method is from optimal (chapter 11): every test episode against its upper bound
(:mod:`mcs.analysis.bounds`), every method as a percentage of the bound and of the oracles
(:mod:`mcs.analysis.oracles`), and the oracles' rules on each policy's UAV trajectories, from the result
records of the analysis jobs.
"""

from __future__ import annotations

import json

import numpy as np

from mcs.experiments.methods import label
from mcs.reports.plotting import select_records
from mcs.reports.table import Table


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
        for value, bound in zip(
            record["evaluation"]["processed_mbit_episodes"], bounds[point(record)], strict=True
        ):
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
        own = {
            r["seed"]: float(r["evaluation"]["processed_mbit_mean"]) for r in select_records(records, source)
        }
        seeds = [r["seed"] for r in runs if r["seed"] in own]
        rule = {
            name: np.mean(
                [r["oracles"][source][name]["processed_mbit_mean"] for r in runs if r["seed"] in own]
            )
            for name in ("fixed", "observed", "full")
        }
        mine = np.mean([own[s] for s in seeds])
        rows.append(
            (
                label(source),
                str(len(seeds)),
                f"{mine:.1f}",
                f"{rule['fixed']:.1f}",
                f"{rule['observed']:.1f}",
                f"{rule['full']:.1f}",
                f"{rule['full'] / mine:.3f}",
            )
        )
    return Table(
        ("UAV trajectories of", "seeds", "policy itself", "fixed", "observed", "full", "full / itself"),
        rows,
        title="the oracles' rules on each policy's UAV trajectories (Mbit per episode, test episodes)",
        notes=(
            "nearest-UAV association and equal splits in every rule; fixed and observed fitted on "
            "the validation episodes",
        ),
    )


def optimality_table(records: list[dict], methods: tuple[str, ...]) -> Table:
    """Every method at the default scenario as a percentage of the upper bound and of each oracle
    (the oracles on the heuristic's UAV trajectories, and on the method's own where they were run):
    the ratio of the mean processed data over the test episodes, mean over seeds."""
    bounds = select_records(records, "upper-bound")
    oracle_runs = select_records(records, "oracles")
    if len(bounds) != 1 or not oracle_runs:
        raise ValueError(
            f"the default point needs one upper-bound record and its oracles records, got "
            f"{len(bounds)} upper-bound and {len(oracle_runs)} oracles records"
        )
    bound_mean = float(np.mean(bounds[0]["bound"]["bound_mbit_episodes"]))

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
        cells.append(
            "-"
            if None in own
            else f"{100 * np.mean([p / o for p, o in zip(processed, own, strict=True)]):.1f}"
        )
        rows.append((label(method), str(len(runs)), *cells))
    return Table(
        ("method", "seeds", "Mbit", "% bound", "% fixed*", "% observed*", "% full*", "% own full"),
        rows,
        notes=(
            f"upper bound {bound_mean:.1f} Mbit per episode; * the oracles on the heuristic's "
            "UAV trajectories; own full: full information on the method's own UAV trajectories",
        ),
    )
