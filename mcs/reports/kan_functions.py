"""What a trained KAN head learned: its univariate functions, how close each one is to a straight
line on the inputs it really sees, and the same policy with every function replaced by that line.

A KAN layer's output ``o`` is ``y_o = sum_i phi_{o,i}(z_i)`` with ``phi_{o,i}(z) = w_b[o, i] SiLU(z) +
sum_m c[o, i, m] B_m(z)`` (:mod:`mcs.agents.kan`): one learned curve per input-output pair ("edge"). The KAN
papers read these curves as the network's explanation. Two questions a reader can check here: what
do the curves of a trained actor look like where its inputs actually fall (:func:`layer_inputs`,
:func:`edge_functions`), and would straight lines do as well (:func:`linear_fits`,
:func:`linearised`: cubic B-splines reproduce any straight line exactly on the grid, with the
coefficients ``a + b t*_m`` at the Greville abscissae ``t*_m``, so the linearised layer is the same
module with other numbers).
"""

from __future__ import annotations

import numpy as np
import torch

from mcs.agents.kan import KANLayer, bspline_basis_closed_form, extended_knots
from mcs.agents.networks import KANHead
from mcs.envs.evaluate import evaluate
from mcs.experiments.records import load_record_policy
from mcs.model.config import ScenarioConfig


def group_layer(policy, group: str) -> KANLayer:
    """The KAN layer of the shared network of ``group`` (``ValueError`` unless it is one KAN head)."""
    actors = policy.actors.get(group)
    if actors is None or len(actors.networks) != 1 or not isinstance(actors.networks[0].head, KANHead):
        raise ValueError(f"group {group!r} must have one shared network with a KAN head")
    return actors.networks[0].head.kan


def layer_inputs(policy, group: str, cfg, episodes: int, seed: int) -> np.ndarray:
    """(M, in) the inputs of ``group``'s KAN layer over ``evaluate(policy, cfg, episodes, seed)``."""
    layer = group_layer(policy, group)
    seen: list[np.ndarray] = []
    handle = layer.register_forward_pre_hook(
        lambda _module, args: seen.append(args[0].detach().double().numpy())
    )
    try:
        evaluate(policy, cfg, episodes=episodes, seed=seed)
    finally:
        handle.remove()
    return np.concatenate([s.reshape(-1, layer.in_features) for s in seen])


@torch.no_grad()
def edge_functions(layer: KANLayer, z) -> np.ndarray:
    """(out, in, P): every edge's ``phi_{o,i}`` at the points ``z`` (P,) (cubic layers only)."""
    if layer.spline_order != 3:
        raise ValueError(f"edge_functions needs a cubic layer, got spline order {layer.spline_order}")
    z = torch.as_tensor(np.asarray(z, dtype=np.float64))
    bases = bspline_basis_closed_form(z, layer.grid_size)  # (P, G+3)
    coeff = layer.spline_coeff.detach().double()  # (out, in, G+3)
    spline = torch.einsum("pm,oim->oip", bases, coeff)
    base = layer.base_weight.detach().double()[..., None] * torch.nn.functional.silu(z)
    return (spline + base).numpy()


@torch.no_grad()
def linear_fits(layer: KANLayer, inputs: np.ndarray) -> dict[str, np.ndarray]:
    """Least-squares line ``a + b z`` of every edge over the observed values of its input.

    Returns ``slope``, ``intercept`` and ``r2`` (the share of the edge's variance over those inputs
    that the line explains; 1 for an edge that is constant there), each (out, in)."""
    inputs = np.asarray(inputs, dtype=np.float64)
    if inputs.ndim != 2 or inputs.shape[1] != layer.in_features:
        raise ValueError(f"inputs must be (M, {layer.in_features}), got {inputs.shape}")
    out, width = layer.out_features, layer.in_features
    slope, intercept, r2 = np.empty((out, width)), np.empty((out, width)), np.empty((out, width))
    for i in range(width):
        z = inputs[:, i]
        values = edge_functions(layer, z)[:, i, :]  # (out, M)
        design = np.stack([np.ones_like(z), z], axis=1)
        coef, *_ = np.linalg.lstsq(design, values.T, rcond=None)  # (2, out)
        residual = values - (design @ coef).T
        total = ((values - values.mean(axis=1, keepdims=True)) ** 2).sum(axis=1)
        explained = 1.0 - (residual**2).sum(axis=1) / np.where(total > 0, total, 1.0)
        intercept[:, i], slope[:, i], r2[:, i] = coef[0], coef[1], np.where(total > 0, explained, 1.0)
    return {"slope": slope, "intercept": intercept, "r2": r2}


def greville_abscissae(grid_size: int) -> torch.Tensor:
    """(G + 3,) ``t*_m = (t_{m+1} + t_{m+2} + t_{m+3}) / 3``: sum_m t*_m B_m(z) = z on the grid."""
    knots = extended_knots(grid_size, 3)
    return (knots[1:-3] + knots[2:-2] + knots[3:-1]) / 3.0


@torch.no_grad()
def linearised(policy, group: str, inputs: np.ndarray):
    """A copy of ``policy`` whose ``group`` KAN layer has every edge replaced by its line
    (:func:`linear_fits`): SiLU weights 0, spline coefficients ``a + b t*_m``."""
    copy = policy.frozen_copy()
    layer = group_layer(copy, group)
    fits = linear_fits(layer, inputs)
    abscissae = greville_abscissae(layer.grid_size).to(layer.spline_coeff.dtype)
    line = (
        torch.as_tensor(fits["intercept"], dtype=abscissae.dtype)[..., None]
        + torch.as_tensor(fits["slope"], dtype=abscissae.dtype)[..., None] * abscissae
    )
    layer.spline_coeff.copy_(line)
    layer.base_weight.zero_()
    copy.actors[group].refresh()
    return copy


def linearisation_study(records: list[dict], out_dir, group: str = "user") -> list[dict]:
    """For every stored policy in ``records`` (CKAN-HAPPO runs): the straight-line fits of its
    ``group`` KAN layer on the inputs of its validation episodes, and the linearised policy scored on
    its test episodes. One row per record: ``seed``, ``r2`` (every edge's), ``processed`` (the record's
    test score) and ``linearised`` (the linearised policy's, same episodes)."""
    rows = []
    for record in records:
        cfg = ScenarioConfig.from_dict(record["config"])
        episodes = record["budget_spec"]["eval_episodes"]
        policy = load_record_policy(record, out_dir)
        inputs = layer_inputs(policy, group, cfg, episodes, record["seeds"]["validation"][0])
        lines = linearised(policy, group, inputs)
        score = evaluate(lines, cfg, episodes=episodes, seed=record["seeds"]["test"][0])
        rows.append(
            {
                "seed": record["seed"],
                "r2": linear_fits(group_layer(policy, group), inputs)["r2"],
                "processed": record["evaluation"]["processed_mbit_mean"],
                "linearised": score["processed_mbit_mean"],
                "inputs": inputs,
            }
        )
    return rows
