"""The building blocks of the actors: :class:`~mcs.agents.networks.layers.MLP`, the 1-D
:class:`~mcs.agents.networks.layers.CNNTrunk` and the :class:`~mcs.agents.networks.layers.KANHead`.

Each is initialised as in the HAPPO authors' code (orthogonal weights, zero biases) and counts its
own parameters.
"""

from __future__ import annotations

import torch
from torch import nn

from mcs.agents.kan import KANLayer
from mcs.agents.networks.config import ACTIVATIONS, INIT_GAINS, count_parameters
from mcs.core.validation import POSITIVE_INT, check, one_of


class MLP(nn.Module):
    """Fully connected network ``in -> hidden layers -> out``.

    Orthogonal weights (gain of the activation for hidden layers, ``output_gain`` for the last
    layer), zero biases, as in the HAPPO authors' code.
    """

    def __init__(
        self,
        in_features: int,
        hidden_sizes: tuple[int, ...],
        out_features: int,
        activation: str = "relu",
        output_gain: float = 1.0,
    ):
        super().__init__()
        check("MLP in_features", in_features, POSITIVE_INT)
        check("MLP out_features", out_features, POSITIVE_INT)
        check("MLP activation", activation, one_of(tuple(ACTIVATIONS)))
        for h in hidden_sizes:
            check("MLP hidden size", h, POSITIVE_INT)
        self.in_features = in_features
        self.out_features = out_features
        sizes = (in_features, *hidden_sizes, out_features)
        layers: list[nn.Module] = []
        for i in range(len(sizes) - 1):
            linear = nn.Linear(sizes[i], sizes[i + 1])
            last = i == len(sizes) - 2
            nn.init.orthogonal_(linear.weight, gain=output_gain if last else INIT_GAINS[activation])
            nn.init.zeros_(linear.bias)
            layers.append(linear)
            if not last:
                layers.append(ACTIVATIONS[activation]())
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)

    def num_parameters(self) -> int:
        return count_parameters(self)


class CNNTrunk(nn.Module):
    """1-D CNN over the observation as a 1-channel signal of length ``obs_dim``.

    Conv1d layers with ``channels`` outputs, kernel ``kernel_size``, "same" padding and the
    activation after each; the output is flattened to ``out_features = channels[-1] * obs_dim``.
    Parameters: sum over layers of c_out * (c_in * kernel_size + 1).

    The first layer (one input channel) is computed as one matrix product with its banded
    (obs_dim, c_out * obs_dim) matrix, built from the layer's weights in every call
    (:meth:`banded_first_layer`): the same sums as the convolution, which at these sizes (1 input
    channel, 3 taps) a matrix product does several times faster, backward included. Later layers
    (several input channels) run as ``nn.Conv1d``. The modules and their parameters are the
    ``nn.Conv1d`` layers' either way, so saved weights load unchanged.
    """

    def __init__(
        self,
        obs_dim: int,
        channels: tuple[int, ...] = (8, 16),
        kernel_size: int = 3,
        activation: str = "relu",
    ):
        super().__init__()
        check("CNNTrunk obs_dim", obs_dim, POSITIVE_INT)
        check("CNNTrunk activation", activation, one_of(tuple(ACTIVATIONS)))
        self.obs_dim = obs_dim
        layers: list[nn.Module] = []
        c_in = 1
        for c_out in channels:
            conv = nn.Conv1d(c_in, c_out, kernel_size, padding=kernel_size // 2)
            nn.init.orthogonal_(conv.weight, gain=INIT_GAINS[activation])
            nn.init.zeros_(conv.bias)
            layers += [conv, ACTIVATIONS[activation]()]
            c_in = c_out
        self.convs = nn.Sequential(*layers)
        self.out_features = channels[-1] * obs_dim
        # taps[k, i, o] = 1 where input position i meets tap k of the kernel centred on output o
        offsets = torch.arange(obs_dim).view(-1, 1) - torch.arange(obs_dim).view(1, -1) + kernel_size // 2
        taps = (offsets.unsqueeze(0) == torch.arange(kernel_size).view(-1, 1, 1)).float()
        self.register_buffer("taps", taps, persistent=False)

    def banded_first_layer(self) -> torch.Tensor:
        """The first convolution as a matrix W (obs_dim, c_out * obs_dim), output channel-major:
        ``x @ W + b`` equals ``conv(x)`` flattened; the zero padding is the band's missing corners."""
        weight = self.convs[0].weight[:, 0, :]  # (c_out, kernel_size)
        return torch.einsum("ck,kio->ico", weight, self.taps.to(weight.dtype)).reshape(self.obs_dim, -1)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """``obs`` (N, obs_dim) -> (N, out_features)."""
        first, activation = self.convs[0], self.convs[1]
        bias = first.bias.repeat_interleave(self.obs_dim)
        x = activation(torch.addmm(bias, obs, self.banded_first_layer()))  # (N, c_out * obs_dim)
        if len(self.convs) == 2:
            return x
        return self.convs[2:](x.view(obs.shape[0], first.out_channels, self.obs_dim)).flatten(-2)

    def num_parameters(self) -> int:
        return count_parameters(self)


class KANHead(nn.Module):
    """Linear bottleneck -> tanh(LayerNorm) -> one KAN layer.

    The tanh(LayerNorm) keeps the KAN input inside its grid (-1, 1); LayerNorm normalises each
    sample over its own features only, so nothing depends on the batch. Parameters:
    (in + 1) * bottleneck + 2 * bottleneck + bottleneck * out * (G + k + 1).
    """

    def __init__(
        self,
        in_features: int,
        out_features: int,
        bottleneck: int = 16,
        grid_size: int = 5,
        spline_order: int = 3,
        init_scale: float = 1.0,
        basis: str = "dense",
    ):
        super().__init__()
        self.bottleneck = nn.Linear(in_features, bottleneck)
        nn.init.orthogonal_(self.bottleneck.weight)
        nn.init.zeros_(self.bottleneck.bias)
        self.norm = nn.LayerNorm(bottleneck)
        self.kan = KANLayer(
            bottleneck, out_features, grid_size, spline_order, init_scale=init_scale, basis=basis
        )
        self.in_features = in_features
        self.out_features = out_features

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.kan(torch.tanh(self.norm(self.bottleneck(x))))

    def num_parameters(self) -> int:
        return count_parameters(self)
