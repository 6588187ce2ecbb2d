"""GAE (mcs.agents.buffer.compute_gae) against hand-computed examples."""

import pytest
import torch

from mcs.agents.buffer import compute_gae


def column(values):
    """(T,) -> (T, 1, 1): one environment, one value head."""
    return torch.tensor(values, dtype=torch.float64).reshape(-1, 1, 1)


def flags(values):
    return torch.tensor(values, dtype=torch.bool).reshape(-1, 1)


REWARDS = column([1.0, 2.0, 3.0])
VALUES = column([0.5, 1.0, 1.5])  # V(s_0), V(s_1), V(s_2)
NEXT_VALUES = column([1.0, 1.5, 2.0])  # V(s_1), V(s_2), V(s_3)


def test_three_steps_with_bootstrap():
    # gamma 0.9, lambda 0.8 (gamma lambda = 0.72):
    # delta_0 = 1 + 0.9 * 1.0 - 0.5 = 1.4, delta_1 = 2 + 0.9 * 1.5 - 1.0 = 2.35,
    # delta_2 = 3 + 0.9 * 2.0 - 1.5 = 3.3
    # A_2 = 3.3, A_1 = 2.35 + 0.72 * 3.3 = 4.726, A_0 = 1.4 + 0.72 * 4.726 = 4.80272
    adv, ret = compute_gae(REWARDS, VALUES, NEXT_VALUES, flags([0, 0, 0]), flags([0, 0, 1]), 0.9, 0.8)
    assert adv.flatten().tolist() == pytest.approx([4.80272, 4.726, 3.3], abs=1e-12)
    assert ret.flatten().tolist() == pytest.approx([5.30272, 5.726, 4.8], abs=1e-12)


def test_three_steps_terminal_at_the_end():
    # delta_2 = 3 - 1.5 = 1.5 (no bootstrap), A_1 = 2.35 + 0.72 * 1.5 = 3.43, A_0 = 1.4 + 0.72 * 3.43 = 3.8696
    adv, ret = compute_gae(REWARDS, VALUES, NEXT_VALUES, flags([0, 0, 1]), flags([0, 0, 1]), 0.9, 0.8)
    assert adv.flatten().tolist() == pytest.approx([3.8696, 3.43, 1.5], abs=1e-12)
    assert ret.flatten().tolist() == pytest.approx([4.3696, 4.43, 3.0], abs=1e-12)


def test_episode_boundary_cuts_the_chain():
    # an episode ends (terminal) after step 1; step 2 belongs to the next episode
    # delta_0 = 1.4, delta_1 = 2 - 1.0 = 1.0, delta_2 = 3.3;
    # A_2 = 3.3, A_1 = 1.0, A_0 = 1.4 + 0.72 * 1.0 = 2.12
    adv, _ = compute_gae(REWARDS, VALUES, NEXT_VALUES, flags([0, 1, 0]), flags([0, 1, 0]), 0.9, 0.8)
    assert adv.flatten().tolist() == pytest.approx([2.12, 1.0, 3.3], abs=1e-12)


def test_truncation_bootstraps_but_cuts_the_chain():
    # truncated after step 1 with V(final state) = 1.5 bootstrapped:
    # delta_1 = 2 + 0.9 * 1.5 - 1 = 2.35, A_1 = 2.35
    adv, _ = compute_gae(REWARDS, VALUES, NEXT_VALUES, flags([0, 0, 0]), flags([0, 1, 0]), 0.9, 0.8)
    assert adv.flatten().tolist() == pytest.approx([1.4 + 0.72 * 2.35, 2.35, 3.3], abs=1e-12)


def test_gamma_per_head_and_monte_carlo_limit():
    rewards = torch.cat([REWARDS, REWARDS], dim=-1)  # two heads, same data
    values = torch.cat([VALUES, VALUES], dim=-1)
    next_values = torch.cat([NEXT_VALUES, NEXT_VALUES], dim=-1)
    gamma = torch.tensor([0.0, 1.0], dtype=torch.float64)
    adv, _ = compute_gae(rewards, values, next_values, flags([0, 0, 1]), flags([0, 0, 1]), gamma, 1.0)
    # gamma 0: A_t = r_t - V(s_t); gamma = lambda = 1: A_t = sum of the remaining rewards - V(s_t)
    assert adv[:, 0, 0].tolist() == pytest.approx([0.5, 1.0, 1.5], abs=1e-12)
    assert adv[:, 0, 1].tolist() == pytest.approx([6.0 - 0.5, 5.0 - 1.0, 3.0 - 1.5], abs=1e-12)


def test_shape_mismatch_raises():
    with pytest.raises(ValueError, match="rewards, values and next_values"):
        compute_gae(REWARDS, VALUES[:2], NEXT_VALUES, flags([0, 0, 1]), flags([0, 0, 1]), 0.9, 0.8)
