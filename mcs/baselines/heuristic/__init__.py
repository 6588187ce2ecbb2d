"""The heuristic baseline: the bar a learned policy has to clear.

Every agent acts on its own observation only, like a trained actor
(book: Modelling decisions, 'Observations and state'):

- **Users** associate with the nearest UAV (3-D distance, the one the channel sees) and use one fixed
  time partition (xi1, xi2). Raw actions: xi encoded by the inverse of the environment's map
  (book: Modelling decisions, 'From actions to decisions'), beta
  one-hot on the nearest UAV (raw 1.0 for it, -1.0 for the others).
- **UAVs** split bandwidth and CPU equally among their associated users (all weights raw 1.0; the
  environment normalises the weights among the associated users). A UAV does not see which
  users chose it, but it sees every user position and every UAV position, so it recomputes the users'
  nearest-UAV rule itself, from the same float32 numbers and with the same arithmetic, hence exactly
  the users' choice. It flies towards the centroid of its users (a UAV nobody chose: towards its
  nearest user) at altitude Z_min (the best channel; higher only to keep the separation d_min from a
  lower-indexed UAV nearby), with a speed-aware braking rule (it can always stop at the target and
  before the area's walls), a repulsion from UAVs about to come closer than 1.5 d_min, and a speed
  cap that keeps the flight power plus its computing energy within the UAV's energy budget (both
  known to it: the budget is in its observation).
- **Velocity memory.** The UAV velocity is not in the observation. The policy remembers, per
  environment, last slot's observed positions, velocity estimate and acceleration action, and
  propagates them through the known kinematics (``mcs.model.mobility.uav_kinematics_step``), which gives
  the velocity exactly. A new episode is detected by the observed positions jumping away from the
  prediction (or by ``reset(num_envs)``, which :func:`mcs.envs.evaluate.evaluate` calls); the velocity then
  starts at 0, as at every reset
  (book: Modelling decisions, 'Chosen constants of the default scenario').

The fixed partition is chosen by :func:`~mcs.baselines.heuristic.search.grid_search_partition` on episodes
that are never test episodes (a training stream by default, the validation episodes in the book's result
files): a coarse grid, then hill climbs on finer and finer lattices until no neighbour on the 0.025 lattice is
better. :func:`~mcs.baselines.heuristic.search.heuristic_policy` runs it for its ``cfg`` and memoises the
result per (cfg, search settings) in-process (``GridSearchResult.seconds`` records its cost).

The agents live in :mod:`mcs.baselines.heuristic.policy`, the search in :mod:`mcs.baselines.heuristic.search`;
this package exports both.
"""

from mcs.baselines.heuristic.policy import (
    BRAKING_FRACTION,
    ENERGY_MARGIN,
    NEW_EPISODE_JUMP_M,
    REPULSION_HORIZON,
    SEPARATION_MARGIN,
    SPEED_CANDIDATES,
    HeuristicPolicy,
    nearest_uav,
    uavs_view,
    users_view,
    xi_to_raw,
)
from mcs.baselines.heuristic.search import (
    COARSE_STEPS,
    LATTICE,
    REFINE_STEPS,
    GridSearchResult,
    grid_search_partition,
    heuristic_policy,
)

__all__ = [
    "BRAKING_FRACTION",
    "COARSE_STEPS",
    "ENERGY_MARGIN",
    "LATTICE",
    "NEW_EPISODE_JUMP_M",
    "REFINE_STEPS",
    "REPULSION_HORIZON",
    "SEPARATION_MARGIN",
    "SPEED_CANDIDATES",
    "GridSearchResult",
    "HeuristicPolicy",
    "grid_search_partition",
    "heuristic_policy",
    "nearest_uav",
    "users_view",
    "uavs_view",
    "xi_to_raw",
]
