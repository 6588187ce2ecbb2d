"""The KAN layer and its B-spline bases (mcs/agents/kan.py; book: Modelling decisions, 'The networks')."""

import math

import pytest
import torch
import torch.nn.functional as F
from torch.func import functional_call, grad, stack_module_state, vmap

from mcs.agents.kan import (
    KANLayer,
    bspline_basis,
    bspline_basis_closed_form,
    bspline_basis_cox_de_boor,
    cubic_bspline_local,
    extended_knots,
)

G = 5
H = 2.0 / G  # knot spacing


def reference_output(layer: KANLayer, z: torch.Tensor) -> torch.Tensor:
    """y_o = sum_i [w_b[o,i] SiLU(z_i) + sum_m c[o,i,m] B_m(z_i)] with the Cox-de Boor bases."""
    bases = bspline_basis_cox_de_boor(z, layer.grid_size, layer.spline_order)
    return F.silu(z) @ layer.base_weight.t() + torch.einsum("nim,oim->no", bases, layer.spline_coeff)


def interior_points(n: int, generator: torch.Generator, low: float = -1.0, high: float = 1.0) -> torch.Tensor:
    """float64 points in (low, high) at least 0.05 h away from every knot."""
    x = low + (high - low) * torch.rand(n, generator=generator, dtype=torch.float64)
    offset = torch.remainder(x + 1.0, H)
    return torch.where(offset < 0.05 * H, x + 0.05 * H, torch.where(offset > 0.95 * H, x - 0.05 * H, x))


def test_extended_knots():
    knots = extended_knots(5, 3)
    assert knots.shape == (12,)  # G + 2k + 1
    assert torch.allclose(
        knots,
        torch.tensor([-2.2, -1.8, -1.4, -1.0, -0.6, -0.2, 0.2, 0.6, 1.0, 1.4, 1.8, 2.2], dtype=torch.float64),
        atol=1e-15,
    )


@pytest.mark.parametrize("grid_size", [3, 5, 8])
def test_closed_form_equals_cox_de_boor(grid_size):
    h = 2.0 / grid_size
    x = torch.cat(
        [
            torch.linspace(-1.0 - 3 * h - 0.3, 1.0 + 3 * h + 0.3, 20001, dtype=torch.float64),
            extended_knots(grid_size, 3),  # exactly on the knots
            torch.tensor([-1e6, -1e3, 1e3, 1e6], dtype=torch.float64),
        ]
    )
    reference = bspline_basis_cox_de_boor(x, grid_size, 3)
    closed = bspline_basis_closed_form(x, grid_size)
    assert reference.shape == closed.shape == (x.numel(), grid_size + 3)
    assert (closed - reference).abs().max().item() < 1e-12
    assert bspline_basis is bspline_basis_cox_de_boor


def test_local_values_by_hand():
    # x = -1 is the knot t_3: interval j = 3, t = 0: B_0..B_3 = 1/6, 4/6, 1/6, 0
    index, values = cubic_bspline_local(torch.tensor([-1.0], dtype=torch.float64), 5)
    assert index.tolist() == [3]
    assert torch.allclose(values, torch.tensor([[1 / 6, 4 / 6, 1 / 6, 0.0]], dtype=torch.float64), atol=1e-15)
    # x = 0: u = 1/0.4 + 3 = 5.5, j = 5, t = 1/2: 1/48, 23/48, 23/48, 1/48
    index, values = cubic_bspline_local(torch.tensor([0.0], dtype=torch.float64), 5)
    assert index.tolist() == [5]
    assert torch.allclose(values, torch.tensor([[1, 23, 23, 1]], dtype=torch.float64) / 48, atol=1e-15)
    # x = 0 lies in [-0.2, 0.2): the dense bases are nonzero at B_2..B_5 only
    dense = bspline_basis_closed_form(torch.tensor([0.0], dtype=torch.float64), 5)[0]
    assert torch.allclose(
        dense, torch.tensor([0, 0, 1, 23, 23, 1, 0, 0], dtype=torch.float64) / 48, atol=1e-15
    )


def test_partition_of_unity_inside_grid():
    x = torch.linspace(-1.0, 1.0, 4001, dtype=torch.float64)
    for bases in (bspline_basis_cox_de_boor(x, 5, 3), bspline_basis_closed_form(x, 5)):
        assert (bases >= 0).all()
        assert (bases.sum(-1) - 1.0).abs().max().item() < 1e-12
    # away from the knots exactly 4 bases are nonzero (k + 1)
    g = torch.Generator().manual_seed(0)
    interior = interior_points(500, g)
    assert ((bspline_basis_closed_form(interior, 5) > 0).sum(-1) == 4).all()


def test_bases_zero_outside_extended_grid():
    edge = 1.0 + 3 * H
    x = torch.tensor([-1e6, -edge - 1e-9, edge, edge + 1e-9, 1e3, 1e6], dtype=torch.float64)
    assert bspline_basis_cox_de_boor(x, 5, 3).abs().max().item() == 0.0
    assert bspline_basis_closed_form(x, 5).abs().max().item() == 0.0
    # on the extension (1 < |x| < 1 + 3h) bases exist but no longer sum to 1
    ext = torch.tensor([-1.5, 1.5], dtype=torch.float64)
    sums = bspline_basis_closed_form(ext, 5).sum(-1)
    assert ((sums > 0) & (sums < 1 - 1e-3)).all()


@pytest.mark.parametrize("basis", ["dense", "gather", "cox-de-boor"])
def test_layer_equals_formula(basis):
    torch.manual_seed(0)
    layer = KANLayer(6, 4, basis=basis).double()
    z = torch.cat(
        [
            4.0 * torch.rand(50, 6, dtype=torch.float64) - 2.0,  # inside, extension and beyond
            torch.full((1, 6), 1e6, dtype=torch.float64),
            torch.full((1, 6), -1e3, dtype=torch.float64),
        ]
    )
    expected = reference_output(layer, z)
    assert (layer(z) - expected).abs().max().item() < 1e-12  # grad path
    with torch.no_grad():
        assert (layer(z) - expected).abs().max().item() < 1e-12  # inference path
    # leading dimensions are kept
    assert layer(z.reshape(2, 26, 6)).shape == (2, 26, 4)


def test_dense_backward_equals_autograd_of_reference():
    torch.manual_seed(1)
    fast = KANLayer(5, 3).double()
    ref = KANLayer(5, 3, basis="cox-de-boor").double()
    ref.load_state_dict(fast.state_dict())
    z = 5.0 * torch.rand(40, 5, dtype=torch.float64) - 2.5
    grads = []
    for layer in (fast, ref):
        zz = z.clone().requires_grad_(True)
        (layer(zz) * torch.arange(1.0, 4.0, dtype=torch.float64)).sum().backward()
        grads.append((zz.grad, layer.base_weight.grad, layer.spline_coeff.grad))
    for a, b in zip(*grads, strict=True):
        assert (a - b).abs().max().item() < 1e-12


@pytest.mark.parametrize("basis", ["dense", "gather"])
def test_gradcheck_inputs(basis):
    torch.manual_seed(2)
    g = torch.Generator().manual_seed(2)
    layer = KANLayer(3, 2, basis=basis).double()
    z = interior_points(12, g).reshape(4, 3).requires_grad_(True)
    assert torch.autograd.gradcheck(layer, (z,), eps=1e-6, atol=1e-7)


@pytest.mark.parametrize("basis", ["dense", "gather"])
def test_gradcheck_inputs_and_coefficients(basis):
    torch.manual_seed(3)
    g = torch.Generator().manual_seed(3)
    layer = KANLayer(3, 2, basis=basis).double()
    # inside the grid and on the extension (1 < |z| < 2.2), away from knots
    z = torch.cat([interior_points(9, g), interior_points(6, g, 1.0, 2.2)]).reshape(5, 3).requires_grad_(True)
    base = layer.base_weight.detach().clone().requires_grad_(True)
    coeff = layer.spline_coeff.detach().clone().requires_grad_(True)

    def f(z, base, coeff):
        return functional_call(layer, {"base_weight": base, "spline_coeff": coeff}, (z,))

    assert torch.autograd.gradcheck(f, (z, base, coeff), eps=1e-6, atol=1e-7)


def test_far_outside_inputs_finite():
    torch.manual_seed(4)
    for basis in ("dense", "gather", "cox-de-boor"):
        layer = KANLayer(4, 3, basis=basis)
        z = torch.tensor([[1e3, -1e6, 1e30, -3.0], [0.5, -1e38, 2.3, 1e6]], requires_grad=True)
        y = layer(z)
        y.sum().backward()
        assert torch.isfinite(y).all() and torch.isfinite(z.grad).all()
        assert all(torch.isfinite(p.grad).all() for p in layer.parameters())
        # beyond the extended grid the spline branch is 0: only SiLU(z) w_b remains
        far = torch.tensor([[1e3, -1e6, 1e30, -3.0]])
        with torch.no_grad():
            assert torch.allclose(layer(far), F.silu(far) @ layer.base_weight.t(), rtol=1e-6, atol=1e-6)
        # and the coefficients get no gradient from it
        layer.zero_grad()
        layer(far).sum().backward()
        assert layer.spline_coeff.grad.abs().max().item() == 0.0


def test_batch_independent():
    torch.manual_seed(5)
    for dtype, tol in ((torch.float64, 1e-12), (torch.float32, 1e-6)):
        layer = KANLayer(16, 7).to(dtype)
        z = (2.0 * torch.rand(64, 16) - 1.0).to(dtype)
        z[10] = 1e4  # an extreme sample must not change the others
        with torch.no_grad():
            batch_out = layer(z)
            single = torch.cat([layer(z[i : i + 1]) for i in range(z.shape[0])])
            permuted = layer(z.flip(0)).flip(0)
        assert torch.allclose(batch_out, single, rtol=tol, atol=tol)
        assert torch.allclose(batch_out, permuted, rtol=tol, atol=tol)
        # the training path gives the same numbers
        assert torch.allclose(layer(z.clone().requires_grad_(True)), batch_out, rtol=tol, atol=tol)


def test_fits_sin3x():
    torch.manual_seed(6)
    x = torch.linspace(-1.0, 1.0, 201).unsqueeze(-1)
    y = torch.sin(3.0 * x)
    layer = KANLayer(1, 1)
    optimiser = torch.optim.Adam(layer.parameters(), lr=0.05)
    for _ in range(300):
        optimiser.zero_grad()
        loss = (layer(x) - y).square().mean()
        loss.backward()
        optimiser.step()
    mse = (layer(x) - y).square().mean().item()
    # least squares over SiLU + 8 cubic bases reaches ~4.6e-6; the best straight line only ~0.086
    assert mse < 1e-4
    a = torch.cat([x, torch.ones_like(x)], 1)
    line = torch.linalg.lstsq(a, y).solution
    assert (a @ line - y).square().mean().item() > 0.05


def test_parameter_count_and_init_scale():
    layer = KANLayer(16, 43)
    assert layer.num_parameters() == 16 * 43 * (5 + 3 + 1)
    assert KANLayer(4, 2, grid_size=7, spline_order=2).num_parameters() == 4 * 2 * (7 + 2 + 1)
    torch.manual_seed(7)
    small = KANLayer(16, 7, init_scale=0.01)
    assert small.base_weight.abs().max().item() <= 0.01 / math.sqrt(16)
    with torch.no_grad():
        assert small(2.0 * torch.rand(100, 16) - 1.0).abs().max().item() < 0.02


def test_other_orders_use_cox_de_boor():
    torch.manual_seed(8)
    layer = KANLayer(3, 2, spline_order=2).double()
    z = 2.0 * torch.rand(10, 3, dtype=torch.float64) - 1.0
    assert (layer(z) - reference_output(layer, z)).abs().max().item() < 1e-12
    x = torch.linspace(-1, 1, 101, dtype=torch.float64)
    assert (bspline_basis_cox_de_boor(x, 4, 2).sum(-1) - 1).abs().max().item() < 1e-12


def test_bad_arguments():
    with pytest.raises(ValueError, match="in_features"):
        KANLayer(0, 3)
    with pytest.raises(ValueError, match="basis"):
        KANLayer(2, 3, basis="spline")
    with pytest.raises(ValueError, match="grid_size"):
        KANLayer(2, 3, grid_size=0)
    with pytest.raises(ValueError, match=r"in_features=4.*\(5, 3\)"):
        KANLayer(4, 2)(torch.zeros(5, 3))


def test_vmap_over_stacked_layers():
    torch.manual_seed(9)
    layers = [KANLayer(4, 3) for _ in range(5)]
    params, buffers = stack_module_state(layers)
    template = KANLayer(4, 3).to("meta")
    z = 2.0 * torch.rand(5, 10, 4) - 1.0

    def forward(p, b, x):
        return functional_call(template, (p, b), (x,))

    with torch.no_grad():
        out = vmap(forward)(params, buffers, z)
    expected = torch.stack([layer(z[i]) for i, layer in enumerate(layers)])
    assert (out - expected).abs().max().item() < 1e-6
    # gradients through the hand-written backward under vmap (per-layer grads)
    grads = vmap(grad(lambda p, x: functional_call(template, p, (x,)).square().sum()))(params, z)
    layers[2](z[2]).square().sum().backward()
    assert (grads["spline_coeff"][2] - layers[2].spline_coeff.grad).abs().max().item() < 1e-6
    assert (grads["base_weight"][2] - layers[2].base_weight.grad).abs().max().item() < 1e-6
