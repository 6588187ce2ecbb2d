"""mcs.analysis.bounds: the per-episode upper bound on the processed data of any policy."""

from __future__ import annotations

import numpy as np
import pytest

from mcs.analysis.bounds import (
    episode_streams,
    episode_upper_bound,
    slot_bounds,
    uav_energy_can_bind,
    upper_bounds,
)
from mcs.baselines.heuristic import HeuristicPolicy, xi_to_raw
from mcs.envs.evaluate import EVAL_SEED, ConstantPolicy, RandomPolicy, evaluate
from mcs.envs.vector_env import BITS_PER_MBIT, VectorUAVMCS
from mcs.model.config import ScenarioConfig

CFG = ScenarioConfig()
FAST = {"depth": 2, "search_points": 4, "search_iterations": 5}  # coarser, still valid


def _run(policy, cfg, num_envs, seed):
    """One evaluation batch by hand: per-slot processed data, user positions and the fading the
    policy's own links saw (recovered from its uplink rates; NaN where a user sent nothing)."""
    env = VectorUAVMCS(cfg, num_envs=num_envs, seed=seed)
    user_obs, uav_obs = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset(num_envs)
    N, K = cfg.num_slots, cfg.num_users
    processed = np.zeros((num_envs, N))
    positions = np.zeros((num_envs, N, K, 2))
    fading = np.full((num_envs, N, K), np.nan)
    for n in range(N):
        positions[:, n] = env.user_position
        uav_before = env.uav_position.copy()
        user_actions, uav_actions = policy.act(user_obs, uav_obs, deterministic=True)
        step = env.step(user_actions, uav_actions)
        info = step.info
        processed[:, n] = info["processed_mbit"]
        sent = info["offloaded_mbit"] * BITS_PER_MBIT
        xi = info["xi"]
        band = info["bandwidth_hz"]
        ok = info["scheduled"] & (band > 0) & (sent > 0)
        rate = sent / ((1 - xi[..., 0]) * xi[..., 1] * cfg.slot_s)
        gain = (
            np.expm1(rate * np.log(2) / np.where(ok, band, 1.0)) * cfg.noise_w_per_hz * band / cfg.tx_power_w
        )
        uav = np.take_along_axis(uav_before, np.maximum(info["association"], 0)[..., None], axis=1)
        dist2 = ((positions[:, n] - uav[..., :2]) ** 2).sum(-1) + uav[..., 2] ** 2
        fading[:, n] = np.where(ok, gain * dist2 / cfg.gain_at_1m, np.nan)
        user_obs, uav_obs = step.user_obs, step.uav_obs
    return processed, positions, fading


def test_random_stream_does_not_depend_on_the_actions():
    stream = episode_streams(CFG, EVAL_SEED, 3)
    for policy in (HeuristicPolicy(CFG), ConstantPolicy(), RandomPolicy(CFG, seed=3)):
        _, positions, fading = _run(policy, CFG, 3, EVAL_SEED)
        np.testing.assert_array_equal(positions, stream["user_position"])
        seen = ~np.isnan(fading)
        assert seen.mean() > 0.3
        np.testing.assert_allclose(fading[seen], stream["fading"][seen], rtol=1e-6)
    env = VectorUAVMCS(CFG, num_envs=3, seed=EVAL_SEED)
    env.reset(seed=EVAL_SEED)
    for name in ("sensing_rate_bps", "user_cycles_per_bit", "user_energy_budget_j", "uav_cycles_per_bit"):
        np.testing.assert_array_equal(getattr(env, name), stream[name])


def test_no_policy_exceeds_the_bound_episode_by_episode():
    episodes = 16
    bounds = upper_bounds(CFG, episodes, EVAL_SEED, **FAST)
    bound = np.array(bounds["bound_mbit_episodes"])
    free = np.array(bounds["uncoupled_mbit_episodes"])
    assert bound.shape == (episodes,)
    assert np.all(bound <= free)
    policies = [
        HeuristicPolicy(CFG),
        HeuristicPolicy(CFG, xi=(0.75, 0.5)),
        RandomPolicy(CFG, seed=1),
        ConstantPolicy(),
        ConstantPolicy(user_action=np.r_[xi_to_raw((0.6, 0.3)), np.linspace(1, -1, CFG.num_uavs)]),
    ]
    for policy in policies:
        got = np.array(evaluate(policy, CFG, episodes, EVAL_SEED)["processed_mbit_episodes"])
        assert np.all(got <= bound), (policy, got.max(), (got / bound).max())
    # slot by slot too, for the heuristic (the bound is a sum of per-slot bounds)
    per_slot = episode_upper_bound(CFG, EVAL_SEED, num_envs=4, per_slot=True, **FAST)
    processed, _, _ = _run(HeuristicPolicy(CFG), CFG, 4, EVAL_SEED)
    assert per_slot.shape == processed.shape
    assert np.all(processed <= per_slot)


def test_upper_bounds_uses_the_evaluation_batches():
    a = upper_bounds(CFG, 3, EVAL_SEED, num_envs=2, **FAST)["bound_mbit_episodes"]
    first = episode_upper_bound(CFG, EVAL_SEED, num_envs=2, **FAST)
    second = episode_upper_bound(CFG, EVAL_SEED + 1, num_envs=1, **FAST)
    np.testing.assert_allclose(a, np.r_[first, second])


class _FixedNoise:
    """Stands in for the environment's generator: every normal draw is 0 except a fixed first row,
    so the fading of user k is the same in every environment of a batch."""

    def __init__(self, first_row):
        self.first_row = np.asarray(first_row, dtype=np.float64)

    def standard_normal(self, shape):
        out = np.zeros(shape)
        out[0] = self.first_row
        return out


def test_brute_force_on_one_slot_of_a_tiny_network():
    cfg = ScenarioConfig(num_users=2, num_uavs=1, num_slots=1)
    o, ck, budget, cu = (
        np.array([8e6, 6e6]),
        np.array([300.0, 150.0]),
        np.array([0.12, 0.2]),
        np.array([250.0]),
    )
    noise = np.array([0.5, -1.0])
    k = cfg.rician_k
    fading = (np.sqrt(k / (k + 1)) + np.sqrt(0.5 / (k + 1)) * noise) ** 2
    xi_grid = np.linspace(0.01, 0.99, 41)
    shares = np.linspace(0.0, 1.0, 11)
    x1, x2, bw, cpu = (v.ravel() for v in np.meshgrid(xi_grid, xi_grid, shares, shares, indexing="ij"))
    E = len(x1)
    env = VectorUAVMCS(cfg, num_envs=E, seed=0)
    env.reset(seed=0)
    env.user_position[:] = 500.0  # both users right below the UAV: distance Z_min, as the bound assumes
    env.uav_position[:] = [500.0, 500.0, cfg.altitude_min_m]
    env.uav_velocity[:] = 0.0
    env.sensing_rate_bps[:] = o
    env.user_cycles_per_bit[:] = ck
    env.user_energy_budget_j[:] = budget
    env.uav_cycles_per_bit[:] = cu
    env.rng = _FixedNoise(noise)
    raw_xi = xi_to_raw(np.stack([x1, x2], axis=-1))  # (E, 2): both users take the same (xi1, xi2)
    user_actions = np.concatenate([np.repeat(raw_xi[:, None, :], 2, axis=1), np.ones((E, 2, 1))], axis=2)
    uav_actions = np.zeros((E, 1, 3 + 2 * 2))
    uav_actions[:, 0, 3:5] = 2 * np.stack([bw, 1 - bw], axis=-1) - 1  # bandwidth weights -> shares
    uav_actions[:, 0, 5:7] = 2 * np.stack([cpu, 1 - cpu], axis=-1) - 1
    per_user = env.step(user_actions, uav_actions).info["user_processed_mbit"]  # (E, 2)
    # for each (bandwidth, CPU) split, each user takes its best partition; then the best split
    per_user = per_user.reshape(len(xi_grid) ** 2, len(shares) ** 2, 2).max(axis=0)
    brute = per_user.sum(axis=1).max()
    bounds = slot_bounds(cfg, o[None], ck[None], budget[None], cu[None], fading[None])
    dual, free = float(bounds["dual"][0]), float(bounds["uncoupled"][0])
    print(
        f"brute force {brute:.4f} Mbit, dual bound {dual:.4f} (+{100 * (dual / brute - 1):.2f}%), "
        f"uncoupled {free:.4f} (+{100 * (free / brute - 1):.2f}%)"
    )
    assert brute <= dual <= free
    assert dual <= 1.1 * brute  # not absurdly loose


def test_uav_energy_cannot_bind_by_default():
    assert not uav_energy_can_bind(CFG)
    assert uav_energy_can_bind(CFG.replace(uav_energy_budget_j=(150.0, 350.0)))


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: upper_bounds(CFG, 0), "episodes"),
        (lambda: upper_bounds(CFG, 2, seed=-1), "seed"),
        (lambda: upper_bounds(CFG, 2, num_envs=0), "num_envs"),
        (lambda: upper_bounds("default", 2), "cfg"),
        (lambda: episode_upper_bound(CFG, seed=1.5), "seed"),
        (lambda: episode_streams(CFG, 0, num_envs=True), "num_envs"),
        (lambda: slot_bounds(CFG, np.ones(3), np.ones(3), np.ones(3), np.ones(5), np.ones(3)), "fading"),
        (lambda: slot_bounds(CFG, 1, 1, 1, np.ones(5), -np.ones(20)), "fading"),
    ],
)
def test_bad_arguments_raise_value_error_naming_them(call, name):
    with pytest.raises(ValueError, match=name):
        call()


def test_relaxation_rate_helpers_are_certified():
    from mcs.analysis.relaxation import _bandwidth_lower, _offload_bound, _rate

    snr = np.array([1e6, 1e8, 1e10])  # S = p |g|^2 / N0 (Hz)
    band = np.array([0.0, 1e6, 1e6])
    assert _rate(band, snr).tolist() == pytest.approx([0.0, *(1e6 * np.log2(1.0 + snr[1:] / 1e6))])
    rate = np.array([1e5, 5e6, 2e7])
    low = _bandwidth_lower(rate, snr)
    assert np.all(_rate(low, snr) <= rate) and np.all(_rate(low * 1.01, snr) > rate)  # just below R^{-1}
    assert np.isinf(_bandwidth_lower(np.array([2e6]), np.array([1e6]))[0])  # above S / ln 2: unreachable
    # the priced offload value, max over B of min(a R(B), Y) (1 - nu / c) - lam B, against a fine grid
    up, comp, cap, lam, nu = 0.3, 0.5, 4e6, 0.05, 0.1
    grid = np.linspace(0.0, 1e7, 200001)
    brute = np.max(np.minimum(up * _rate(grid, 1e8), cap) * (1.0 - nu / comp) - lam * grid)
    bound = _offload_bound(*(np.array([v]) for v in (up, comp, cap, 1e8, lam, nu)), 1e7)[0]
    assert brute <= bound <= brute * 1.01
