"""Every path the trainer was made faster on, held against the path it replaced: the same inputs give
the same outputs and gradients to round-off (the KAN basis is held against the Cox-de Boor recursion
in tests/test_kan.py). The speed itself is measured in ``python -m benchmarks.bench speed``."""

from __future__ import annotations

import ctypes
import ctypes.util

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from mcs.agents.happo import HAPPOConfig, HAPPOTrainer
from mcs.agents.happo.critics import StackedCritics, distinct_entries
from mcs.agents.happo.trainer import adam
from mcs.agents.networks import CNNTrunk, gaussian_log_prob
from mcs.agents.train import train
from mcs.core.allocator import keep_freed_memory
from mcs.core.kernels import ARITHMETIC, prediction_interval
from mcs.envs.multiagent import UAVMCSVecEnv
from mcs.experiments import RUNS_DIR
from mcs.experiments.records import read_record
from mcs.model.config import ScenarioConfig


def reference_trunk(trunk: CNNTrunk, obs: torch.Tensor) -> torch.Tensor:
    """The trunk as it was computed before: every layer through ``nn.Conv1d``."""
    return trunk.convs(obs.unsqueeze(-2)).flatten(-2)


@pytest.mark.parametrize(("channels", "kernel_size"), [((4,), 3), ((8, 16), 3), ((3,), 5), ((2, 5), 5)])
def test_banded_trunk_equals_the_convolution_with_its_gradients(channels, kernel_size):
    torch.manual_seed(0)
    trunk = CNNTrunk(11, channels, kernel_size).double()
    with torch.no_grad():  # nonzero biases, so the band's bias term is checked too
        for layer in trunk.convs[::2]:
            layer.bias.normal_()
    obs = torch.randn(6, 11, dtype=torch.float64)
    weights = torch.randn(6, trunk.out_features, dtype=torch.float64)
    grads = []
    for forward in (trunk, lambda x: reference_trunk(trunk, x)):
        trunk.zero_grad(set_to_none=True)
        x = obs.clone().requires_grad_(True)
        out = forward(x)
        (out * weights).sum().backward()
        grads.append((out.detach(), x.grad, *(p.grad for p in trunk.parameters())))
    for new, old in zip(*grads, strict=True):
        assert new.shape == old.shape
        assert (new - old).abs().max().item() < 1e-12


def test_banded_trunk_in_float32_is_the_convolution_to_round_off():
    torch.manual_seed(1)
    trunk = CNNTrunk(35, (4,))
    obs = torch.randn(512, 35)
    new, old = trunk(obs), reference_trunk(trunk, obs)
    assert torch.allclose(new, old, rtol=1e-6, atol=1e-6)
    # the band is zero outside the kernel's reach: the "same" padding, not a wrap-around
    band = trunk.banded_first_layer().detach().reshape(35, 4, 35)
    rows, cols = torch.meshgrid(torch.arange(35), torch.arange(35), indexing="ij")
    assert band.permute(0, 2, 1)[(rows - cols).abs() > 1].abs().sum().item() == 0.0


def test_the_gaussian_log_prob_equals_the_distributions():
    torch.manual_seed(2)
    mean = torch.randn(40, 3, 5, dtype=torch.float64, requires_grad=True)
    log_std = (0.3 * torch.randn(3, 5, dtype=torch.float64)).requires_grad_(True)
    actions = torch.randn(40, 3, 5, dtype=torch.float64)
    new = gaussian_log_prob(actions, mean, log_std)
    old = torch.distributions.Normal(mean, log_std.exp().expand_as(mean)).log_prob(actions).sum(-1)
    assert new.shape == (40, 3)
    assert (new - old).abs().max().item() < 1e-12
    new_grads = torch.autograd.grad(new.sum(), (mean, log_std))
    old_grads = torch.autograd.grad(old.sum(), (mean, log_std))
    for a, b in zip(new_grads, old_grads, strict=True):
        assert (a - b).abs().max().item() < 1e-12


def test_the_fused_adam_takes_the_steps_of_the_per_tensor_one():
    torch.manual_seed(3)
    start = [torch.randn(64, 33), torch.randn(33), torch.randn(5, 7, 3)]
    runs = []
    for make in (
        lambda ps: adam(ps, 1e-3, 1e-5),
        lambda ps: torch.optim.Adam(ps, lr=1e-3, eps=1e-5, foreach=False),
    ):
        params = [torch.nn.Parameter(p.clone()) for p in start]
        optimizer = make(params)
        generator = torch.Generator().manual_seed(4)
        for _ in range(20):
            for p in params:
                p.grad = torch.randn(p.shape, generator=generator)
            optimizer.step()
        runs.append(params)
    assert optimizer.defaults["fused"] is not True  # the second is the per-tensor path
    for new, old in zip(*runs, strict=True):
        assert torch.allclose(new, old, rtol=1e-5, atol=1e-6)
    assert runs[0][0].sub(start[0]).abs().max().item() > 1e-3  # 20 steps of 1e-3 moved the weights


def test_freed_memory_stays_in_the_heap():
    libc = ctypes.CDLL(ctypes.util.find_library("c"))
    if not hasattr(libc, "mallinfo2"):
        pytest.skip("not glibc: keep_freed_memory does nothing there")

    class MallInfo2(ctypes.Structure):  # glibc's struct mallinfo2
        _fields_ = [
            (name, ctypes.c_size_t)
            for name in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks")
            + ("uordblks", "fordblks", "keepcost")
        ]

    libc.mallinfo2.restype = MallInfo2
    assert keep_freed_memory() and keep_freed_memory()  # takes both settings, and again
    block = torch.empty(8 << 20, dtype=torch.uint8)  # 8 MiB: glibc's default would mmap it
    during = libc.mallinfo2()
    del block
    after = libc.mallinfo2()
    assert during.hblkhd < (8 << 20) <= during.arena  # served from the heap, not mapped
    assert after.fordblks >= (8 << 20)  # and, freed, kept there for the next tensor
    x = F.relu(torch.randn(4)).sum()  # the process still computes
    assert torch.isfinite(x)


def test_the_critics_on_distinct_quantities_equal_the_critics_on_the_whole_state():
    torch.manual_seed(5)
    sources = np.array([0, 3, 1, 3, 0, 2, 3, 1, 4])  # 9 entries, 5 quantities
    first, copies = distinct_entries(sources)
    assert np.array_equal(sources[first], np.arange(5)) and np.array_equal(first[copies], first[sources])
    full = StackedCritics(4, 9, (6, 5)).double()
    distinct = StackedCritics(4, 9, (6, 5), copies=copies).double()
    distinct.load_state_dict(full.state_dict())
    quantities = torch.randn(7, 5, dtype=torch.float64)
    state = quantities[:, torch.as_tensor(sources)]  # every copy holds its quantity
    weights = torch.randn(7, 4, dtype=torch.float64)
    outputs = []
    for critics, x in ((full, state), (distinct, quantities)):
        critics.zero_grad(set_to_none=True)
        values = critics(x)
        (values * weights).sum().backward()
        outputs.append((values.detach(), *(p.grad for p in critics.parameters())))
    for new, old in zip(outputs[1], outputs[0], strict=True):
        assert new.shape == old.shape and (new - old).abs().max().item() < 1e-12
    with pytest.raises(ValueError, match=r"expected shape \(B, 5\)"):
        distinct(state)


def test_the_networks_state_holds_its_distinct_quantities_and_the_critics_read_each_once():
    for cfg in (ScenarioConfig(), ScenarioConfig(num_users=6, num_uavs=2, compact_state=True)):
        env = UAVMCSVecEnv(cfg, num_envs=2, seed=0)
        first, copies = distinct_entries(env.state_sources)
        _, state = env.reset(seed=1)
        rng = np.random.default_rng(2)
        for _ in range(4):
            actions = {g.name: rng.uniform(-1, 1, (2, g.size, g.act_dim)) for g in env.groups}
            state = env.step(actions).state
            assert np.array_equal(state[:, first][:, copies], state)  # each entry is a copy of its quantity
    paper = UAVMCSVecEnv(ScenarioConfig(), num_envs=1)
    assert (paper.state_dim, len(distinct_entries(paper.state_sources)[0])) == (781, 121)
    trainer = HAPPOTrainer(paper, HAPPOConfig(num_envs=1))
    assert trainer.buffer.states.shape[-1] == trainer.critic.num_inputs == 121


#: The windows of the learning curve compared (episodes): the second half of each of the first two
#: sets of 10 iterations after the first 10.
WINDOWS = ((320, 640), (640, 960))


def test_a_short_training_run_learns_as_the_committed_runs_of_the_earlier_arithmetic_did():
    """The faster trainer trains CKAN-HAPPO for 960 episodes of seeds 0 and 1; the committed records of the
    same job (the paper's scenario, the default trainer, seeds 0-4, made at an earlier commit with the
    earlier arithmetic, mcs.core.kernels.ARITHMETIC) give the seed-to-seed spread of the same episodes.
    Each window's processed data must lie in the 95% prediction interval of a new seed from those 5
    (mcs.core.kernels.prediction_interval, the rule a retraining on other kernels is held to)."""
    committed = [
        read_record(RUNS_DIR / f"paper__ckan-happo__default__f9065f__seed{seed}.json") for seed in range(5)
    ]
    assert all(HAPPOConfig.from_dict(r["trainer_config"]) == HAPPOConfig() for r in committed)
    assert all(r["machine"].get("kernels", {}).get("arithmetic", 1) != ARITHMETIC for r in committed)
    for seed in (0, 1):
        mbit = train("ckan-happo", episodes=WINDOWS[-1][1], seed=seed).curves["processed_mbit"]
        for start, end in WINDOWS:
            low, high = prediction_interval(
                [float(r["curves"]["processed_mbit"][start:end].mean()) for r in committed]
            )
            assert low <= float(mbit[start:end].mean()) <= high, (seed, start, end, low, high)
