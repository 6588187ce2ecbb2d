"""mcs.reports.kan_functions: the edges sum to the layer, the lines are exact B-spline lines, the fits and
the linearised policy do what they say."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mcs.agents.happo import HAPPOConfig, HAPPOTrainer
from mcs.agents.kan import KANLayer, bspline_basis_closed_form
from mcs.envs.multiagent import UAVMCSVecEnv
from mcs.model.config import ScenarioConfig
from mcs.reports.kan_functions import (
    edge_functions,
    greville_abscissae,
    group_layer,
    layer_inputs,
    linear_fits,
    linearised,
)

TINY = ScenarioConfig(num_users=3, num_uavs=2, num_slots=4)


def _layer(seed=0):
    torch.manual_seed(seed)
    return KANLayer(4, 3, grid_size=5).double()


def test_the_edges_sum_to_the_layer():
    layer = _layer()
    z = torch.rand(50, 4, dtype=torch.float64) * 1.8 - 0.9
    with torch.no_grad():
        expected = layer(z).numpy()  # (50, 3)
    total = sum(edge_functions(layer, z[:, i].numpy())[:, i, :] for i in range(4))  # (3, 50)
    np.testing.assert_allclose(total.T, expected, rtol=1e-10, atol=1e-12)


def test_greville_coefficients_reproduce_a_line_on_the_grid():
    z = torch.linspace(-1.0, 1.0, 101, dtype=torch.float64)
    bases = bspline_basis_closed_form(z, 5)
    np.testing.assert_allclose((bases @ greville_abscissae(5)).numpy(), z.numpy(), atol=1e-12)
    np.testing.assert_allclose(bases.sum(-1).numpy(), 1.0, atol=1e-12)


def test_linear_fits_find_lines_and_measure_curvature():
    layer = _layer()
    with torch.no_grad():
        layer.base_weight.zero_()
        layer.spline_coeff.copy_(0.3 + 2.0 * greville_abscissae(5).double())  # every edge 0.3 + 2 z
        layer.spline_coeff[1, 2] = torch.tensor([0.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 0.0])  # a wiggle
    inputs = np.random.default_rng(0).uniform(-0.9, 0.9, (400, 4))
    fits = linear_fits(layer, inputs)
    straight = np.ones((3, 4), dtype=bool)
    straight[1, 2] = False
    np.testing.assert_allclose(fits["slope"][straight], 2.0, rtol=1e-9)
    np.testing.assert_allclose(fits["intercept"][straight], 0.3, rtol=1e-9)
    np.testing.assert_allclose(fits["r2"][straight], 1.0, rtol=1e-12)
    assert fits["r2"][1, 2] < 0.5
    with pytest.raises(ValueError, match="inputs must be"):
        linear_fits(layer, inputs[:, :2])


def test_layer_inputs_and_the_linearised_policy():
    config = HAPPOConfig(actor_kind="ckan", num_envs=2)
    policy = HAPPOTrainer(UAVMCSVecEnv(TINY, num_envs=2, seed=0), config, seed=0).snapshot()
    inputs = layer_inputs(policy, "user", TINY, episodes=2, seed=10_000)
    assert inputs.shape == (2 * TINY.num_slots * TINY.num_users, group_layer(policy, "user").in_features)
    assert np.all(np.abs(inputs) < 1.0)  # tanh(LayerNorm(.)) keeps them on the grid
    lines = linearised(policy, "user", inputs)
    fits = linear_fits(group_layer(policy, "user"), inputs)
    layer = group_layer(lines, "user")
    z = torch.as_tensor(inputs[:20], dtype=layer.spline_coeff.dtype)
    with torch.no_grad():
        got = layer(z).double().numpy()
    expected = fits["intercept"].sum(axis=1)[None, :] + inputs[:20] @ fits["slope"].T
    np.testing.assert_allclose(got, expected, rtol=1e-4, atol=1e-5)
    # the original is left alone
    assert not torch.equal(group_layer(policy, "user").spline_coeff, layer.spline_coeff)
    with pytest.raises(ValueError, match="one shared network with a KAN head"):
        group_layer(policy, "uav")


def test_plot_kan_edges_draws_one_line_per_input():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mcs.reports.plotting import plot_kan_edges

    layer = _layer()
    inputs = np.random.default_rng(1).uniform(-0.8, 0.8, (300, 4))
    fig, ax = plt.subplots()
    r2 = plot_kan_edges(ax, layer, inputs, output=1)
    assert len(ax.lines) == 4 and r2.shape == (4,)
    np.testing.assert_array_equal(r2, linear_fits(layer, inputs)["r2"][1])
    plt.close(fig)


def test_linearisation_study_scores_the_lines_on_the_test_episodes(tmp_path):
    from mcs.envs.evaluate import evaluate
    from mcs.experiments.methods import store_policy
    from mcs.reports.kan_functions import linearisation_study

    config = HAPPOConfig(actor_kind="ckan", num_envs=2)
    policy = HAPPOTrainer(UAVMCSVecEnv(TINY, num_envs=2, seed=0), config, seed=0).snapshot()
    record = {
        "job": "tiny",
        "seed": 3,
        "config": TINY.to_dict(),
        "budget_spec": {"eval_episodes": 2},
        "seeds": {"validation": [10_000], "test": [20_000]},
        "evaluation": evaluate(policy, TINY, episodes=2, seed=20_000),
        "policy": store_policy(policy, tmp_path, "tiny"),
    }
    (row,) = linearisation_study([record], tmp_path)
    inputs = layer_inputs(policy, "user", TINY, episodes=2, seed=10_000)
    np.testing.assert_array_equal(row["inputs"], inputs)
    expected = evaluate(linearised(policy, "user", inputs), TINY, episodes=2, seed=20_000)[
        "processed_mbit_mean"
    ]
    assert row["seed"] == 3 and row["linearised"] == expected
    assert row["processed"] == record["evaluation"]["processed_mbit_mean"] and row["r2"].shape == (
        2 + TINY.num_uavs,
        16,
    )
