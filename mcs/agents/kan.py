"""Kolmogorov-Arnold network layer with cubic B-splines on a fixed grid
(book: Modelling decisions, 'The networks').

The layer computes, for every output ``o``,

    y_o = sum_i [ w_b[o, i] SiLU(z_i) + sum_m c[o, i, m] B_m(z_i) ],

where ``B_0 .. B_{G+k-1}`` are the B-splines of order ``k`` (degree ``k``; cubic for ``k = 3``) on
the uniform grid of ``G`` intervals over [-1, 1] (spacing ``h = 2/G``), extended by ``k`` knots on
each side, so that ``G + k`` bases exist and exactly ``k + 1`` of them are nonzero at any point of
the extended grid.

Behaviour outside [-1, 1]: on the extension (``1 < |z| < 1 + k h``) the bases are the ordinary
B-splines of the extended knot vector (there they no longer sum to one); beyond the extended grid
every basis is exactly 0, so the spline branch gives 0 and passes no gradient there, while the SiLU
branch still does. Outputs and gradients are finite for every finite input. The actor heads map the
layer input with ``tanh(LayerNorm(x))``, so in practice it stays inside (-1, 1).

No grid updates and nothing depends on the other samples of a batch: the output for a sample is
the same alone or inside any batch (PPO compares log-probabilities of one sample under two
parameter sets).

Two implementations of the bases:

* :func:`bspline_basis_cox_de_boor`: the textbook Cox-de Boor recursion, any order: the reference
  (and the book's formula). Too slow for the hot path: k rounds over all G + 2k intervals.
* The closed form for cubic splines on a uniform grid: the interval index ``j`` and the local
  coordinate ``t`` of each input give its 4 nonzero bases as the uniform cubic B-spline polynomials
  (:func:`cubic_bspline_local`, the book's equation). The layer's default (``basis="dense"``, with a
  hand-written backward) writes the same polynomials about each basis' centre, so the dense
  (N, G+3, in) basis tensor is a few element-wise operations on the distances to the centres, with
  no scatter, and meets the coefficients in one matmul; ``basis="gather"`` gathers the 4 matching
  coefficient vectors per input instead. Dense is the default because the gathered (N, in, 4, out)
  tensor is larger than the basis tensor as soon as out > 2; ``benchmarks.networks_bench`` measures
  both (its report gives the ratio).
  ``basis="cox-de-boor"`` runs the recursion in the layer, for the same measurement.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn
from torch.autograd.function import once_differentiable

from mcs.core.validation import NON_NEGATIVE_INT, POSITIVE_INT, check

GRID_LOW = -1.0
GRID_HIGH = 1.0
KAN_BASIS_MODES = ("dense", "gather", "cox-de-boor")


def _check_grid(grid_size: int, order: int) -> None:
    check("grid_size", grid_size, POSITIVE_INT)
    check("spline order", order, NON_NEGATIVE_INT)


def extended_knots(grid_size: int, order: int, dtype=torch.float64, device=None) -> torch.Tensor:
    """The ``G + 2k + 1`` knots ``t_j = -1 + (j - k) h``, ``h = 2/G``, of the extended uniform grid."""
    _check_grid(grid_size, order)
    h = (GRID_HIGH - GRID_LOW) / grid_size
    steps = torch.arange(-order, grid_size + order + 1, dtype=dtype, device=device)
    return GRID_LOW + h * steps


def bspline_basis_cox_de_boor(x: torch.Tensor, grid_size: int = 5, order: int = 3) -> torch.Tensor:
    """All ``G + k`` B-spline bases at ``x`` by the Cox-de Boor recursion, shape ``x.shape + (G+k,)``.

    B_{j,0}(x) = 1 if t_j <= x < t_{j+1} else 0 (half-open, so every basis is 0 at and beyond the
    right end of the extended grid), and
    B_{j,p}(x) = (x - t_j)/(t_{j+p} - t_j) B_{j,p-1}(x) +
    (t_{j+p+1} - x)/(t_{j+p+1} - t_{j+1}) B_{j+1,p-1}(x).
    """
    t = extended_knots(grid_size, order, dtype=x.dtype, device=x.device)
    # Inputs beyond the extended grid are moved to one spacing beyond it: their bases stay exactly 0
    # and the recursion's (x - t_j) factors stay small, so the gradient is 0 instead of inf * 0 = nan.
    spacing = t[1] - t[0]
    x = x.clamp(t[0] - spacing, t[-1] + spacing).unsqueeze(-1)
    basis = ((x >= t[:-1]) & (x < t[1:])).to(x.dtype)  # degree 0: one indicator per interval
    for p in range(1, order + 1):
        left = (x - t[: -(p + 1)]) / (t[p:-1] - t[: -(p + 1)]) * basis[..., :-1]
        right = (t[p + 1 :] - x) / (t[p + 1 :] - t[1:-p]) * basis[..., 1:]
        basis = left + right
    return basis


bspline_basis = bspline_basis_cox_de_boor  # the general-order basis under its short name


def _grid_position(x: torch.Tensor, grid_size: int) -> tuple[torch.Tensor, float]:
    """``(u, 1/h)``: ``u = (x + 1)/h + 3``, the position of ``x`` in grid spacings from the first
    extended knot t_0, and the inverse spacing (d u / d x)."""
    inv_h = grid_size / (GRID_HIGH - GRID_LOW)
    return x * inv_h + (3.0 - GRID_LOW * inv_h), inv_h


def _cubic_pieces(x: torch.Tensor, grid_size: int):
    """Interval index (float, clamped to -1 .. G+6) and the 4 local cubic pieces at ``x``.

    With ``u`` of :func:`_grid_position` the interval is ``j = floor(u)`` and the local coordinate
    ``t = u - j`` is in [0, 1). With ``s = 1 - t`` the nonzero bases B_{j-3} .. B_j are the uniform
    cubic B-spline pieces s^3/6, 2/3 - t^2 + t^3/2, 2/3 - s^2 + s^3/2, t^3/6 (they sum to 1).
    An input left of the extended grid gets j = -1, right of it j = G+6, so its four pieces belong
    to basis indices outside 0 .. G+2 (callers drop or mask them); t is clamped to [0, 1], which
    keeps every piece finite for any input.
    """
    u, _ = _grid_position(x, grid_size)
    index = torch.floor(u.detach()).clamp(-1.0, grid_size + 6.0)
    t = (u - index).clamp(0.0, 1.0)
    s = 1.0 - t
    t2 = t * t
    s2 = s * s
    b0 = s2 * s * (1.0 / 6.0)
    b3 = t2 * t * (1.0 / 6.0)
    return index, [b0, (2.0 / 3.0) - t2 + 3.0 * b3, (2.0 / 3.0) - s2 + 3.0 * b0, b3]


def cubic_bspline_local(x: torch.Tensor, grid_size: int = 5) -> tuple[torch.Tensor, torch.Tensor]:
    """Interval index and the 4 nonzero cubic bases at ``x`` in closed form.

    Returns ``(index, values)``: ``index`` (int64, ``x.shape``) is the interval ``j`` of the
    extended grid that holds ``x`` (``t_j <= x < t_{j+1}``, ``j`` in ``0 .. G+5``; clamped there for
    inputs outside the extended grid) and ``values`` (``x.shape + (4,)``) are the bases
    ``B_{j-3} .. B_j`` at ``x`` (polynomials in ``_cubic_pieces``), all zero for inputs
    outside the extended grid. A basis ``B_{j-3+k}`` whose index falls outside ``0 .. G+2`` (only for
    ``j < 3`` or ``j > G+2``, on the extension) is not one of the G+3 bases: callers drop it.
    """
    _check_grid(grid_size, 3)
    index, pieces = _cubic_pieces(x, grid_size)
    inside = (index >= 0) & (index <= grid_size + 5)
    values = torch.stack(pieces, dim=-1) * inside.unsqueeze(-1).to(x.dtype)
    return index.clamp(0, grid_size + 5).long(), values


def bspline_basis_closed_form(x: torch.Tensor, grid_size: int = 5) -> torch.Tensor:
    """All ``G + 3`` cubic bases at ``x`` from :func:`cubic_bspline_local`, shape ``x.shape + (G+3,)``.

    Equal to ``bspline_basis_cox_de_boor(x, grid_size, 3)`` to rounding, for every input.
    """
    index, values = cubic_bspline_local(x, grid_size)
    # slot s of the padded tensor holds basis s - 3; the 4 values of interval j go to slots j .. j+3
    slots = index.unsqueeze(-1) + torch.arange(4, device=x.device)
    padded = torch.zeros(x.shape + (grid_size + 9,), dtype=x.dtype, device=x.device)
    return padded.scatter(-1, slots, values)[..., 3 : grid_size + 6]


def _dense_cubic_bases(z: torch.Tensor, grid_size: int, derivative: bool):
    """The layer's fast path: z (N, in) -> bases (N, (G+3)*in) basis-major, and optionally their
    derivatives (N, G+3, in).

    On a uniform grid every basis is one shifted copy of the cardinal cubic B-spline: with
    ``u`` of :func:`_grid_position` (the position in grid spacings from the first extended knot) basis m is
    b(u - m - 2), where ``b(d) = (relu(2 - |d|)^3 - 4 relu(1 - |d|)^3) / 6`` (the pieces
    2/3 - d^2 + |d|^3/2 for |d| < 1 and (2 - |d|)^3/6 for 1 <= |d| < 2 of ``_cubic_pieces``, written
    about the basis' centre) and ``b'(d) = sign(d) (4 relu(1 - |d|)^2 - relu(2 - |d|)^2) / 2``. So the
    dense tensor is a handful of element-wise operations on the distances ``u - centre``: no interval
    index, no scatter, and every basis is exactly 0 (with derivative 0) beyond the extended grid. The
    basis-major layout (the tensors' last dimension is the input) keeps every operation on contiguous
    blocks; the result is a view that matmul reads directly.
    """
    n = z.shape[0]
    num_bases = grid_size + 3
    centres = torch.arange(2.0, num_bases + 2.0, dtype=z.dtype, device=z.device).view(1, -1, 1)
    u, inv_h = _grid_position(z, grid_size)
    distance = u.unsqueeze(1) - centres  # (N, G+3, in): d = u - m - 2
    r = distance.abs()
    outer = (2.0 - r).relu_()
    inner = (1.0 - r).relu_()
    outer_sq, inner_sq = outer * outer, inner * inner
    bases = torch.addcmul(outer_sq * outer, inner_sq, inner, value=-4.0).mul_(1.0 / 6.0)
    if not derivative:
        return bases.view(n, -1), None
    dbases = outer_sq.sub_(inner_sq, alpha=4.0).mul_(distance.sign_()).mul_(-0.5 * inv_h)  # b'(d) du/dx
    return bases.view(n, -1), dbases


def _silu_derivative(z: torch.Tensor) -> torch.Tensor:
    sig = torch.sigmoid(z)
    return sig * (1.0 + z * (1.0 - sig))


class _CubicKANFunction(torch.autograd.Function):
    """y = SiLU(z) W_b^T + B(z) C^T with a hand-written backward, so the basis construction adds
    no autograd nodes. ``coeff`` is (out, (G+3)*in), basis-major.

    Backward: dW_b = g^T SiLU(z), dC = g^T B(z), dz = (g W_b) SiLU'(z) + sum_m (g C)_m B_m'(z).
    Checked against finite differences by ``torch.autograd.gradcheck`` in the tests. First
    derivatives only (PPO needs no more).
    """

    generate_vmap_rule = True

    @staticmethod
    def forward(z, base_weight, coeff, grid_size):
        bases, dbases = _dense_cubic_bases(z, grid_size, derivative=True)
        silu = F.silu(z)
        out = torch.addmm(bases @ coeff.t(), silu, base_weight.t())
        return out, bases, dbases, silu

    @staticmethod
    def setup_context(ctx, inputs, output):
        z, base_weight, coeff, _ = inputs
        _, bases, dbases, silu = output
        ctx.mark_non_differentiable(bases, dbases, silu)
        ctx.save_for_backward(z, silu, bases, dbases, base_weight, coeff)

    @staticmethod
    @once_differentiable
    def backward(ctx, grad_out, _grad_bases, _grad_dbases, _grad_silu):
        z, silu, bases, dbases, base_weight, coeff = ctx.saved_tensors
        grad_z = grad_base = grad_coeff = None
        if ctx.needs_input_grad[1]:
            grad_base = grad_out.t() @ silu
        if ctx.needs_input_grad[2]:
            grad_coeff = grad_out.t() @ bases
        if ctx.needs_input_grad[0]:
            grad_spline = ((grad_out @ coeff).view(dbases.shape) * dbases).sum(1)
            grad_z = grad_spline + (grad_out @ base_weight) * _silu_derivative(z)
        return grad_z, grad_base, grad_coeff, None


class KANLayer(nn.Module):
    """One KAN layer ``in_features -> out_features`` ; input expected in [-1, 1].

    Parameters: ``base_weight`` (out, in), the SiLU branch w_b, and ``spline_coeff`` (out, in, G+k),
    the spline coefficients c: ``in * out * (G + k + 1)`` numbers, no bias.

    ``init_scale`` multiplies the initial weights (base weights uniform in +-1/sqrt(in), spline
    coefficients normal with std 0.1/sqrt(in)); the actor heads pass 0.01 so the first policy is
    close to its mean. ``basis`` picks how the closed-form cubic bases meet the coefficients
    ("dense": the dense basis tensor in closed form + one matmul, hand-written backward; "gather": gather
    the 4 coefficient vectors of each input, autograd; "cox-de-boor": the reference recursion and
    autograd, for measurements). Orders other than 3 always use the Cox-de Boor recursion.
    """

    def __init__(
        self,
        in_features: int,
        out_features: int,
        grid_size: int = 5,
        spline_order: int = 3,
        init_scale: float = 1.0,
        basis: str = "dense",
    ):
        super().__init__()
        for name, value in (("in_features", in_features), ("out_features", out_features)):
            check(f"KANLayer {name}", value, POSITIVE_INT)
        _check_grid(grid_size, spline_order)
        if basis not in KAN_BASIS_MODES:
            raise ValueError(f"KANLayer basis must be one of {KAN_BASIS_MODES}, got {basis!r}")
        self.in_features = in_features
        self.out_features = out_features
        self.grid_size = grid_size
        self.spline_order = spline_order
        self.num_bases = grid_size + spline_order
        self.basis = basis
        self.base_weight = nn.Parameter(torch.empty(out_features, in_features))
        self.spline_coeff = nn.Parameter(torch.empty(out_features, in_features, self.num_bases))
        self.reset_parameters(init_scale)

    def reset_parameters(self, init_scale: float = 1.0) -> None:
        """Base weights U(-s/sqrt(in), s/sqrt(in)); spline coefficients N(0, (0.1 s/sqrt(in))^2)."""
        bound = init_scale / math.sqrt(self.in_features)
        with torch.no_grad():
            self.base_weight.uniform_(-bound, bound)
            self.spline_coeff.normal_(0.0, 0.1 * bound)

    def extra_repr(self) -> str:
        return (
            f"in_features={self.in_features}, out_features={self.out_features}, "
            f"grid_size={self.grid_size}, spline_order={self.spline_order}, basis={self.basis!r}"
        )

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """``z`` (..., in_features) -> (..., out_features)."""
        if z.dim() < 1 or z.shape[-1] != self.in_features:
            raise ValueError(
                f"KANLayer input: expected last dimension in_features={self.in_features}, "
                f"got shape {tuple(z.shape)}"
            )
        lead = z.shape[:-1]
        z = z.reshape(-1, self.in_features)
        if self.spline_order != 3 or self.basis == "cox-de-boor":
            out = self._forward_autograd(z, bspline_basis_cox_de_boor(z, self.grid_size, self.spline_order))
        elif self.basis == "dense":
            out = self._forward_dense(z)
        else:
            out = self._forward_gather(z)
        return out.reshape(lead + (self.out_features,))

    def _coeff_basis_major(self) -> torch.Tensor:
        """spline_coeff as (out, (G+3)*in) with the basis index outermost (matches the bases)."""
        return self.spline_coeff.transpose(1, 2).reshape(self.out_features, -1)

    def _forward_dense(self, z: torch.Tensor) -> torch.Tensor:
        coeff = self._coeff_basis_major()
        needs_grad = torch.is_grad_enabled() and (
            z.requires_grad or self.base_weight.requires_grad or self.spline_coeff.requires_grad
        )
        if needs_grad:
            return _CubicKANFunction.apply(z, self.base_weight, coeff, self.grid_size)[0]
        bases, _ = _dense_cubic_bases(z, self.grid_size, derivative=False)  # inference: no derivatives
        return torch.addmm(bases @ coeff.t(), F.silu(z), self.base_weight.t())

    def _forward_autograd(self, z: torch.Tensor, basis: torch.Tensor) -> torch.Tensor:
        """Reference path: basis (N, in, G+k) and plain autograd."""
        spline = basis.flatten(1) @ self.spline_coeff.flatten(1).t()
        return torch.addmm(spline, F.silu(z), self.base_weight.t())

    def _forward_gather(self, z: torch.Tensor) -> torch.Tensor:
        """Gather the coefficient vectors of the 4 nonzero bases of each input, weight and sum."""
        index, values = cubic_bspline_local(z, self.grid_size)  # (N, in), (N, in, 4)
        width = self.grid_size + 9
        # table row (i, slot s) holds c[:, i, s - 3]; zero rows for slots outside the real bases
        table = F.pad(self.spline_coeff, (3, 3)).permute(1, 2, 0).reshape(self.in_features * width, -1)
        offsets = torch.arange(self.in_features, device=z.device) * width
        rows = (index + offsets).unsqueeze(-1) + torch.arange(4, device=z.device)  # (N, in, 4)
        gathered = F.embedding(rows, table)  # (N, in, 4, out)
        spline = torch.einsum("nik,niko->no", values, gathered)
        return torch.addmm(spline, F.silu(z), self.base_weight.t())

    def num_parameters(self) -> int:
        """``in * out * (G + k + 1)``."""
        return sum(p.numel() for p in self.parameters())
