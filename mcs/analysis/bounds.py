"""A valid upper bound on the processed data of any policy, episode by episode.

:func:`upper_bounds` returns, for the episodes of :func:`mcs.envs.evaluate.evaluate` (same seeds, same
batches, same order), a number that no policy can exceed on that episode, together with a looser
reference bound. The metric bounded is the processed-data metric
(book: Modelling decisions, 'The processed-data metric'): per slot, the sum over scheduled users within
their energy budget of ``D_loc + min(D^comp, D^t, D^s - D_loc)``.

What the episode's random stream fixes
--------------------------------------
``VectorUAVMCS`` draws, at reset, the positions and the per-episode constants (o_k, C_k, E_k^max,
C_u, E_u^max, the Gauss-Markov state) and, in every slot, first the small-scale fading
``|g_hat_k|^2`` of each user (one draw per user, shape (E, K), whichever UAV it joins), then the
Gauss-Markov noise of the user motion. Every draw has a fixed shape and the user motion never reads
an action, so the whole stream, hence the user trajectories, the constants and the fading of every
user in every slot, is the same under every policy (``tests/test_bounds.py`` checks it against three
very different policies, recovering the fading a policy saw from its uplink rates).
:func:`episode_streams` replays the stream and returns these quantities.

The relaxation, slot by slot (each step can only raise the maximum)
--------------------------------------------------------------------
Slots are coupled only through the UAV motion; everything else (budgets, constraints) is per slot.

1. *UAVs anywhere.* Drop the kinematics, the area and the separation: in every slot each UAV may be
   anywhere with z_u in [Z_min, Z_max]. The channel uses the start-of-slot position, whose altitude is
   clamped to that band, so d_{k,u} >= Z_min and ``|g_k|^2 <= beta0 |g_hat_k|^2 / Z_min^2`` for every
   UAV; ``R(B) = B log2(1 + p |g|^2 / (N0 B))`` is increasing in ``|g|^2``, so
   ``R_k(B) <= B log2(1 + S_k / B)`` with ``S_k = p beta0 |g_hat_k|^2 / (N0 Z_min^2)`` (Hz). The user
   positions no longer matter, and the slots decouple.
2. *UAV energy dropped.* A dropped constraint. (It cannot bind anyway when
   ``min_v P(v) delta + kappa (f_u^max)^3 delta <= E_u^max``: sum_k kappa f_{k,u}^3 t_k <=
   kappa (sum_k f_{k,u})^3 delta; :func:`uav_energy_can_bind` checks it, and it holds by default.)
3. *Free local CPU.* The environment sets f_k by Theorem 1; allow any f_k in [0, f_k^max] with the
   energy budget (E_k^max plus ``cfg.energy_tolerance_j``, the slack the metric allows) and
   D_loc <= D^s. Theorem 1's f_k is one such choice whenever the user counts in the metric (its data
   bound gives D_loc <= D^s - D^t); a user over its budget counts 0.
4. *Pooled UAV resources.* Replace the per-UAV constraints sum_{k->u} B_k <= B_u and
   sum_{k->u} f_{k,u} <= f_u^max by their sums: sum_k B_k <= sum_u B_u and
   sum_k f_{k,u(k)} / C_{u(k)} <= sum_u f_u^max / C_u (divide each UAV's CPU constraint by its C_u,
   then add). Keep each user's own caps B_k <= B_u, f_{k,u} <= f_u^max. A user's only use of its UAV
   index is then C_u in its cap, so it takes the UAV with the largest f_u^max / C_u.
5. *Weak duality.* For multipliers lambda, nu >= 0 (bit/Hz and s),
   ``V <= sum_k max(0, Phi_k(lambda, nu)) + lambda sum_u B_u + nu sum_u f_u^max / C_u``, where Phi_k is
   the maximum over user k's decisions of its data minus ``lambda B_k + nu f_{k,u}/C_u``: a maximum of
   a sum over users is at most the sum of the users' maxima once the coupling terms are priced, and
   the priced terms are >= 0 at every feasible point (no convexity needed). 0 is the unscheduled user.
   Any multipliers give a valid bound; :func:`~mcs.analysis.relaxation.slot_bounds` minimises over them (a
   pattern search on an approximate Phi) and then evaluates Phi certified at the multipliers found. At lambda
   = nu = 0 the bound is the *uncoupled* one: every user alone with a whole UAV.

User k's inner maximum Phi_k and how it is certified without trusting any solver's accuracy are in
:mod:`mcs.analysis.relaxation`, with the per-slot bound (:func:`~mcs.analysis.relaxation.slot_bounds`). Its
tightness settings (the depth of the branch and bound, the multiplier search) change only how tight the bound
is, never its validity.
"""

from __future__ import annotations

import time

import numpy as np

from mcs.analysis.relaxation import slot_bounds
from mcs.core.validation import check_int
from mcs.envs.evaluate import EVAL_SEED, evaluation_batches
from mcs.envs.vector_env import VectorUAVMCS
from mcs.model.channel import rician_power_gain
from mcs.model.config import ScenarioConfig, resolve_cfg
from mcs.model.energy import flight_power

__all__ = ["episode_streams", "episode_upper_bound", "slot_bounds", "uav_energy_can_bind", "upper_bounds"]


# ---------------------------------------------------------------------- the random stream
def episode_streams(cfg: ScenarioConfig | None = None, seed: int = EVAL_SEED, num_envs: int = 1) -> dict:
    """What the random stream of ``VectorUAVMCS(cfg, num_envs, seed)`` fixes, whatever the policy does.

    The environment is stepped with all-zero actions; before each step the generator's state is
    copied and the slot's fading is drawn from the copy exactly as ``step`` draws it (its first draw).

    Returns:
        dict of float64 arrays: ``user_position (E, N, K, 2)`` (m, at the start of each slot),
        ``fading (E, N, K)`` (``|g_hat|^2`` of each user), ``sensing_rate_bps``, ``user_cycles_per_bit``,
        ``user_energy_budget_j (E, K)``, ``uav_cycles_per_bit``, ``uav_energy_budget_j (E, U)``.
    """
    cfg = resolve_cfg(cfg)
    seed = check_int("seed", seed, 0)
    num_envs = check_int("num_envs", num_envs, 1)
    env = VectorUAVMCS(cfg, num_envs=num_envs, seed=seed)
    env.reset(seed=seed)
    E, K, U, N = num_envs, cfg.num_users, cfg.num_uavs, cfg.num_slots
    positions = np.empty((E, N, K, 2))
    fading = np.empty((E, N, K))
    zero_user = np.zeros((E, K, env.user_action_dim))
    zero_uav = np.zeros((E, U, env.uav_action_dim))
    out = {
        "sensing_rate_bps": env.sensing_rate_bps.copy(),
        "user_cycles_per_bit": env.user_cycles_per_bit.copy(),
        "user_energy_budget_j": env.user_energy_budget_j.copy(),
        "uav_cycles_per_bit": env.uav_cycles_per_bit.copy(),
        "uav_energy_budget_j": env.uav_energy_budget_j.copy(),
    }
    for n in range(N):
        positions[:, n] = env.user_position
        replay = np.random.Generator(np.random.PCG64())
        replay.bit_generator.state = env.rng.bit_generator.state
        fading[:, n] = rician_power_gain(replay, (E, K), cfg)
        env.step(zero_user, zero_uav)
    out["user_position"] = positions
    out["fading"] = fading
    return out


def uav_energy_can_bind(cfg: ScenarioConfig | None = None) -> bool:
    """Whether a UAV's energy budget could ever limit its computing (step 2 of the module docstring).

    False when the least flight power over all speeds times delta plus the most computing energy,
    kappa (f_u^max)^3 delta, fits the lowest budget the scenario draws.
    """
    cfg = resolve_cfg(cfg)
    speeds = np.linspace(0.0, cfg.max_speed_mps, 20001)
    power = flight_power(np.stack([speeds, np.zeros_like(speeds), np.zeros_like(speeds)], axis=-1), cfg)
    # a grid minimum can overshoot the true minimum by at most max|P'| * spacing
    slope = np.max(np.abs(np.diff(power)))
    least_flight = (power.min() - slope) * cfg.slot_s
    most_compute = cfg.kappa * cfg.uav_cpu_hz**3 * cfg.slot_s
    return bool(least_flight + most_compute > cfg.uav_energy_budget_j[0])


# ---------------------------------------------------------------------- whole episodes
def _stream_slot_bounds(cfg: ScenarioConfig, seed: int, num_envs: int, **settings) -> dict:
    """:func:`~mcs.analysis.relaxation.slot_bounds` for every slot of the ``num_envs`` episodes that ``seed``
    fixes."""
    stream = episode_streams(cfg, seed, num_envs)
    return slot_bounds(
        cfg,
        stream["sensing_rate_bps"][:, None, :],
        stream["user_cycles_per_bit"][:, None, :],
        stream["user_energy_budget_j"][:, None, :],
        np.broadcast_to(stream["uav_cycles_per_bit"][:, None, :], (num_envs, cfg.num_slots, cfg.num_uavs)),
        stream["fading"],
        **settings,
    )


def episode_upper_bound(
    cfg: ScenarioConfig | None = None,
    seed: int = EVAL_SEED,
    num_envs: int = 1,
    per_slot: bool = False,
    coupled: bool = True,
    **settings,
) -> np.ndarray:
    """The dual bound (Mbit) on the episodes of ``VectorUAVMCS(cfg, num_envs, seed)``, reset with ``seed``.

    Returns ``(num_envs,)`` per-episode bounds, or ``(num_envs, N)`` per slot with ``per_slot``;
    ``coupled=False`` returns the uncoupled bound instead. ``settings`` go to
    :func:`~mcs.analysis.relaxation.slot_bounds`.
    """
    bounds = _stream_slot_bounds(resolve_cfg(cfg), seed, num_envs, coupled=coupled, **settings)
    values = bounds["dual" if coupled else "uncoupled"]
    return values if per_slot else values.sum(axis=1)


def upper_bounds(
    cfg: ScenarioConfig | None = None,
    episodes: int = 32,
    seed: int = EVAL_SEED,
    num_envs: int | None = None,
    **settings,
) -> dict:
    """Bounds for exactly the episodes of ``mcs.envs.evaluate.evaluate(policy, cfg, episodes, seed,
    num_envs)``.

    Batch ``b`` is ``VectorUAVMCS(cfg, size, seed + b)``, as in ``evaluate``, so
    ``result["bound_mbit_episodes"][i]`` bounds ``evaluate(...)["processed_mbit_episodes"][i]``.

    Returns:
        dict: ``bound_mbit_episodes`` and ``uncoupled_mbit_episodes`` (lists), ``bound_mbit_mean``,
        ``uncoupled_mbit_mean``, ``episodes``, ``seconds`` (wall time), ``uav_energy_can_bind``.
    """
    cfg = resolve_cfg(cfg)
    batches = evaluation_batches(episodes, seed, num_envs)
    episodes = sum(size for _, size in batches)
    started = time.perf_counter()
    dual, free = [], []
    for batch_seed, size in batches:
        bounds = _stream_slot_bounds(cfg, batch_seed, size, **settings)
        dual.append(bounds["dual"].sum(axis=1))
        free.append(bounds["uncoupled"].sum(axis=1))
    dual, free = np.concatenate(dual), np.concatenate(free)
    return {
        "bound_mbit_episodes": dual.tolist(),
        "uncoupled_mbit_episodes": free.tolist(),
        "bound_mbit_mean": float(dual.mean()),
        "uncoupled_mbit_mean": float(free.mean()),
        "episodes": episodes,
        "seconds": time.perf_counter() - started,
        "uav_energy_can_bind": uav_energy_can_bind(cfg),
    }
