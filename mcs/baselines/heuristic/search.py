"""The heuristic's fixed time partition: a grid search on held-out-from-testing episodes.

:func:`grid_search_partition` scores partitions (xi1, xi2) of
:class:`~mcs.baselines.heuristic.policy.HeuristicPolicy` by :func:`mcs.envs.evaluate.evaluate`: a coarse grid,
then hill climbs on finer and finer lattices. :func:`heuristic_policy` runs it for a scenario and memoises the
result in-process.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from mcs.baselines.heuristic.policy import HeuristicPolicy
from mcs.core.validation import check_int
from mcs.envs.evaluate import evaluate
from mcs.envs.vector_env import XI_EPS
from mcs.model.config import ScenarioConfig, resolve_cfg


@dataclass(frozen=True)
class GridSearchResult:
    """What :func:`grid_search_partition` evaluated and chose.

    Attributes:
        xi: the chosen (xi1, xi2), the best evaluated point.
        processed_mbit: its mean processed Mbit per episode on the search episodes.
        values: every evaluated point, ``{(xi1, xi2): processed_mbit_mean}``.
        lattice_step: spacing of the fine lattice; every lattice neighbour of ``xi`` was evaluated.
        episodes: the number of search episodes (``evaluate(..., episodes, seed)``).
        seed: the seed of their stream.
        seconds: wall time of the search.
    """

    xi: tuple[float, float]
    processed_mbit: float
    values: dict = field(repr=False)
    lattice_step: float
    episodes: int
    seed: int
    seconds: float


COARSE_STEPS = (4, 12, 20, 28, 36)  # xi = n / 40: 0.1, 0.3, 0.5, 0.7, 0.9 in each coordinate
REFINE_STEPS = (4, 2, 1)  # hill-climbing steps on the lattice: 0.1, 0.05, then 0.025
LATTICE = 40  # fine lattice xi = n / 40 (step 0.025), n in 1..39


def grid_search_partition(
    cfg: ScenarioConfig | None = None,
    episodes: int = 64,
    seed: int = 0,
    coarse=COARSE_STEPS,
    refine=REFINE_STEPS,
    lattice: int = LATTICE,
) -> GridSearchResult:
    """Choose the heuristic's fixed (xi1, xi2) by maximising processed Mbit on the given episodes.

    Points live on the lattice xi = n / ``lattice`` (step 0.025 by default). First every pair of the
    coarse grid (indices ``coarse`` in each coordinate: 0.1, 0.3, ..., 0.9, 25 points), then for each
    step s of ``refine`` (0.1, 0.05, 0.025) a hill climb: evaluate the 8 neighbours at distance s of
    the best point so far and move to the best, until none improves. The last step is 1, so every
    lattice neighbour of the result has been evaluated and none is better. Every point is scored by
    :func:`mcs.envs.evaluate.evaluate` with the same ``episodes`` and ``seed`` (common random numbers: the
    comparisons are much sharper than the episode-to-episode spread). The processed-Mbit surface is
    smooth and single-peaked in (xi1, xi2) at the paper's scenario (a full 0.1 grid found the same
    point), and the search costs a few dozen evaluations instead of the 1521 of the whole lattice.
    """
    cfg = resolve_cfg(cfg)
    check_int("episodes", episodes, 1)
    check_int("seed", seed, 0)
    check_int("lattice", lattice, 2)
    lo = int(np.ceil(XI_EPS * lattice))
    hi = int(np.floor((1.0 - XI_EPS) * lattice))
    coarse = [int(n) for n in coarse]
    if not coarse or any(not lo <= n <= hi for n in coarse):
        raise ValueError(f"coarse must be lattice indices in [{lo}, {hi}], got {coarse!r}")
    refine = [int(n) for n in refine]
    if not refine or refine[-1] != 1 or any(n < 1 for n in refine):
        raise ValueError(f"refine must be positive lattice steps ending with 1, got {refine!r}")

    start = time.perf_counter()
    scores: dict[tuple[int, int], float] = {}

    def score(point: tuple[int, int]) -> float:
        if point not in scores:
            policy = HeuristicPolicy(cfg, xi=(point[0] / lattice, point[1] / lattice))
            scores[point] = evaluate(policy, cfg, episodes=episodes, seed=seed)["processed_mbit_mean"]
        return scores[point]

    best = max(((a, b) for a in coarse for b in coarse), key=score)
    for step in refine:
        while True:
            neighbours = [
                (best[0] + da, best[1] + db)
                for da in (-step, 0, step)
                for db in (-step, 0, step)
                if (da or db) and lo <= best[0] + da <= hi and lo <= best[1] + db <= hi
            ]
            candidate = max(neighbours, key=score)
            if scores[candidate] <= scores[best]:
                break
            best = candidate
    return GridSearchResult(
        xi=(best[0] / lattice, best[1] / lattice),
        processed_mbit=scores[best],
        values={(a / lattice, b / lattice): v for (a, b), v in scores.items()},
        lattice_step=1.0 / lattice,
        episodes=int(episodes),
        seed=int(seed),
        seconds=time.perf_counter() - start,
    )


_SEARCH_CACHE: dict = {}


def heuristic_policy(
    cfg: ScenarioConfig | None = None, xi=None, search_episodes: int = 64, search_seed: int = 0
) -> HeuristicPolicy:
    """The heuristic baseline for ``cfg``; usable wherever a trained policy is.

    Args:
        cfg: the scenario (``None``: the paper's).
        xi: a fixed (xi1, xi2); ``None`` runs :func:`grid_search_partition` for ``cfg`` on the episodes
            ``evaluate(..., search_episodes, search_seed)``, memoised per (cfg, search_episodes,
            search_seed) for the life of the process. The default, stream 0, is a training stream; the
            book's result files search on the validation episodes (``mcs.core.seeds.VALIDATION_SEED``).
    """
    cfg = resolve_cfg(cfg)
    if xi is not None:
        return HeuristicPolicy(cfg, xi=xi)
    key = (cfg, search_episodes, search_seed)
    if key not in _SEARCH_CACHE:
        _SEARCH_CACHE[key] = grid_search_partition(cfg, episodes=search_episodes, seed=search_seed)
    search = _SEARCH_CACHE[key]
    return HeuristicPolicy(cfg, xi=search.xi, search=search)
