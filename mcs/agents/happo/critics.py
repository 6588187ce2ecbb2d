"""The critics of the HAPPO trainer: ``H`` value networks in one call
(:class:`~mcs.agents.happo.critics.StackedCritics`) and the running normalisation of their targets
(:class:`~mcs.agents.happo.critics.ValueNorm`)."""

from __future__ import annotations

import torch
from torch import nn

from mcs.agents.networks import INIT_GAINS


class StackedCritics(nn.Module):
    """``H`` independent MLP critics ``state -> hidden layers -> 1`` evaluated in one call.

    Weights are stacked along a leading head axis: the first layer is one matmul
    ``(B, S) @ (S, H * h)``, the others batched matmuls. Initialisation per head as
    :class:`mcs.agents.networks.MLP <mcs.agents.networks.layers.MLP>` (orthogonal, gain sqrt(2) for ReLU
    layers, 1 for the output; zero biases). ``forward(state (B, S)) -> (B, H)``.
    """

    def __init__(self, num_heads: int, state_dim: int, hidden: tuple[int, ...] = (64, 64)):
        super().__init__()
        self.num_heads = H = num_heads
        self.state_dim = state_dim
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
        B, H = state.shape[0], self.num_heads
        w0, b0 = self.weights[0], self.biases[0]
        x = state @ w0.permute(1, 0, 2).reshape(self.state_dim, -1) + b0.reshape(-1)  # (B, H * h0)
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
