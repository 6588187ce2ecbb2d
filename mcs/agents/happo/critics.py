"""The critics of the HAPPO trainer: ``H`` value networks in one call
(:class:`~mcs.agents.happo.critics.StackedCritics`) and the running normalisation of their targets
(:class:`~mcs.agents.happo.critics.ValueNorm`)."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from mcs.agents.networks import INIT_GAINS


def distinct_entries(state_sources) -> tuple[np.ndarray, np.ndarray]:
    """``(first, copies)`` of a state whose entries copy ``state_sources`` (see
    :class:`~mcs.envs.multiagent.MultiAgentVecEnv`): ``first`` (S',) the entry of the state where each
    distinct quantity first appears, ``copies`` (S,) for each entry of the state the quantity it holds,
    so that ``state[:, first][:, copies] == state``."""
    _, first, copies = np.unique(np.asarray(state_sources), return_index=True, return_inverse=True)
    return first, copies.reshape(-1)


class StackedCritics(nn.Module):
    """``H`` independent MLP critics ``state -> hidden layers -> 1`` evaluated in one call.

    Weights are stacked along a leading head axis: the first layer is one matmul
    ``(B, S) @ (S, H * h)``, the others batched matmuls. Initialisation per head as
    :class:`mcs.agents.networks.MLP <mcs.agents.networks.layers.MLP>` (orthogonal, gain sqrt(2) for ReLU
    layers, 1 for the output; zero biases). ``forward(state (B, S)) -> (B, H)``.

    With ``copies`` (S,) (:func:`distinct_entries`), many entries of the state are copies of one
    quantity, and ``forward`` takes the S' distinct quantities ``(B, S')`` instead: the first layer's
    rows of the entries that copy one quantity are summed into one row (``index_add``), so
    ``distinct @ W'`` is ``state @ W`` with the same weights, gradients and Adam steps (autograd sends
    each row of ``W`` the gradient of its sum), at S'/S of the work. On the crowdsensing network the
    781 entries of the state hold 121 quantities.
    """

    def __init__(
        self,
        num_heads: int,
        state_dim: int,
        hidden: tuple[int, ...] = (64, 64),
        copies: np.ndarray | None = None,
    ):
        super().__init__()
        self.num_heads = H = num_heads
        self.state_dim = state_dim
        if copies is not None and np.shape(copies) != (state_dim,):
            raise ValueError(f"StackedCritics copies: expected shape ({state_dim},), got {np.shape(copies)}")
        self.num_inputs = state_dim if copies is None else int(np.max(copies)) + 1
        self.register_buffer(
            "copies", None if copies is None else torch.as_tensor(copies, dtype=torch.long), persistent=False
        )
        sizes = (state_dim, *hidden, 1)
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for i in range(len(sizes) - 1):
            gain = 1.0 if i == len(sizes) - 2 else INIT_GAINS["relu"]
            weight = torch.empty(H, sizes[i + 1], sizes[i])
            for h in range(H):
                nn.init.orthogonal_(weight[h], gain=gain)
            self.weights.append(nn.Parameter(weight.transpose(1, 2).contiguous()))  # (H, in, out)
            self.biases.append(nn.Parameter(torch.zeros(H, sizes[i + 1])))

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        if state.dim() != 2 or state.shape[1] != self.num_inputs:
            raise ValueError(
                f"StackedCritics state: expected shape (B, {self.num_inputs}), got {tuple(state.shape)}"
            )
        B, H = state.shape[0], self.num_heads
        w0, b0 = self.weights[0], self.biases[0]
        w0 = w0.permute(1, 0, 2).reshape(self.state_dim, -1)  # (S, H * h0)
        if self.copies is not None:  # the rows of the copies of one quantity summed: (S', H * h0)
            w0 = w0.new_zeros(self.num_inputs, w0.shape[1]).index_add(0, self.copies, w0)
        x = state @ w0 + b0.reshape(-1)  # (B, H * h0)
        x = torch.relu(x).reshape(B, H, -1).transpose(0, 1)  # (H, B, h0)
        last = len(self.weights) - 1
        for i in range(1, last + 1):
            x = torch.baddbmm(self.biases[i].unsqueeze(1), x, self.weights[i])
            if i < last:
                x = torch.relu(x)
        return x.squeeze(-1).transpose(0, 1)  # (B, H)

    def clip_grad_norm_per_head(self, max_norm: float) -> torch.Tensor:
        """Clip each head's gradient to norm ``max_norm`` on its own; returns the (H,) norms."""
        H = self.num_heads
        squared = sum(p.grad.reshape(H, -1).pow(2).sum(1) for p in self.parameters())
        norms = squared.sqrt()
        scale = (max_norm / (norms + 1e-6)).clamp(max=1.0)
        for p in self.parameters():
            p.grad.mul_(scale.view((H,) + (1,) * (p.dim() - 1)))
        return norms

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())


class ValueNorm:
    """Running normalisation of value targets per head (HARL's ValueNorm).

    Exponential moving averages of the mean and the mean square with weight ``beta``, debiased;
    variance clamped at 1e-2. The critics predict normalised values.
    """

    def __init__(self, num_heads: int, beta: float = 0.99999, eps: float = 1e-5):
        self.beta = beta
        self.eps = eps
        self.running_mean = torch.zeros(num_heads, dtype=torch.float64)
        self.running_mean_sq = torch.zeros(num_heads, dtype=torch.float64)
        self.debiasing_term = torch.zeros((), dtype=torch.float64)

    def update(self, x: torch.Tensor) -> None:
        """Fold a batch ``x`` (N, H) into the averages."""
        x = x.to(torch.float64)
        w = self.beta
        self.running_mean = w * self.running_mean + (1 - w) * x.mean(0)
        self.running_mean_sq = w * self.running_mean_sq + (1 - w) * (x * x).mean(0)
        self.debiasing_term = w * self.debiasing_term + (1 - w)

    def mean_var(self) -> tuple[torch.Tensor, torch.Tensor]:
        debias = self.debiasing_term.clamp(min=self.eps)
        mean = self.running_mean / debias
        var = (self.running_mean_sq / debias - mean * mean).clamp(min=1e-2)
        return mean.float(), var.float()

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        mean, var = self.mean_var()
        return (x - mean) / var.sqrt()

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        mean, var = self.mean_var()
        return x * var.sqrt() + mean

    def state_dict(self) -> dict:
        return {
            "running_mean": self.running_mean.clone(),
            "running_mean_sq": self.running_mean_sq.clone(),
            "debiasing_term": self.debiasing_term.clone(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.running_mean = state["running_mean"].clone()
        self.running_mean_sq = state["running_mean_sq"].clone()
        self.debiasing_term = state["debiasing_term"].clone()
