"""Speed of the actor networks on one CPU thread (book: Modelling decisions, 'The networks').

:func:`bench_networks` prints (and returns) the time of one training step (forward + backward +
Adam step of a PPO-style surrogate ``-mean(log_prob * advantage)``) at batch 320 for the four actor
kinds at the user (obs 20 -> act 7) and UAV (obs 76 -> act 43) sizes, the KAN head alone against
the parameter-matched MLP head, the KAN layer's three basis implementations, and a rollout-sized
forward of many actors with :class:`~mcs.agents.networks.BatchedActors` against a Python loop.

Timing: every candidate of a table runs in interleaved rounds and the fastest round counts (the
machine is shared; the minimum is the least disturbed estimate, :func:`mcs.core.timing.time_interleaved`).
``python -m benchmarks.networks_bench`` runs it; ``python -m benchmarks.bench train`` calls it too.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import torch

from mcs.agents.kan import KANLayer
from mcs.agents.networks import (
    ACTOR_KINDS,
    MLP,
    ActorConfig,
    BatchedActors,
    KANHead,
    kan_head_num_parameters,
    kan_matched_hidden,
    make_actor,
)
from mcs.core.timing import time_interleaved
from mcs.model.config import ScenarioConfig
from mcs.model.layout import ObsLayout

_PAPER = ObsLayout.from_config(ScenarioConfig())  # K = 20, U = 5
USER_SHAPE = (_PAPER.user_obs_dim, _PAPER.user_action_dim)  # (20, 7)
UAV_SHAPE = (_PAPER.uav_obs_dim, _PAPER.uav_action_dim)  # (76, 43)
CKAN_CNN_TIME_BOUND = 1.5  # the CKAN actor's training step may cost at most 1.5x the CNN actor's


def _train_step(module: torch.nn.Module, loss_fn: Callable[[], torch.Tensor]) -> Callable[[], None]:
    optimiser = torch.optim.Adam(module.parameters(), lr=1e-4)

    def step() -> None:
        optimiser.zero_grad(set_to_none=True)
        loss_fn().backward()
        optimiser.step()

    return step


def _actor_step(actor, batch: int, generator: torch.Generator) -> Callable[[], None]:
    obs = torch.rand(batch, actor.obs_dim, generator=generator)
    actions = 0.3 * torch.randn(batch, actor.act_dim, generator=generator)
    advantages = torch.randn(batch, generator=generator)
    return _train_step(actor, lambda: -(actor.log_prob(obs, actions) * advantages).mean())


def _module_step(module: torch.nn.Module, x: torch.Tensor) -> Callable[[], None]:
    return _train_step(module, lambda: module(x).square().mean())


def _actor_tables(
    out: dict,
    label: str,
    obs_dim: int,
    act_dim: int,
    batch: int,
    generator: torch.Generator,
    timer: Callable[..., dict],
    say: Callable,
) -> None:
    """At one (obs, act) shape: the actor kinds' training step, the heads alone and the KAN layer's bases."""
    key = f"{label} {obs_dim}->{act_dim}"
    variants = {kind: (kind, ActorConfig()) for kind in ACTOR_KINDS}
    variants["ckan (gather basis)"] = ("ckan", ActorConfig(kan_basis="gather"))
    variants["ckan (Cox-de Boor basis)"] = ("ckan", ActorConfig(kan_basis="cox-de-boor"))
    actors = {name: make_actor(kind, obs_dim, act_dim, cfg) for name, (kind, cfg) in variants.items()}
    times = timer({n: _actor_step(a, batch, generator) for n, a in actors.items()})
    out["actors"][key] = times
    out["params"][key] = {n: a.num_parameters() for n, a in actors.items() if n in ACTOR_KINDS}
    out["ratios"][key] = {n: t / times["cnn"] for n, t in times.items()}
    say(f"\nactor {key}:")
    say(f"  {'kind':<26}{'params':>9}{'trunk':>8}{'head':>8}{'us/step':>10}{'x cnn':>8}")
    for name, a in actors.items():
        say(
            f"  {name:<26}{a.num_parameters():>9}{a.num_parameters('trunk'):>8}"
            f"{a.num_parameters('head'):>8}{times[name]:>10.0f}{out['ratios'][key][name]:>8.2f}"
        )

    # the heads alone, on trunk-sized features
    features = 16 * obs_dim
    x = torch.rand(batch, features, generator=generator)
    kan_head = KANHead(features, act_dim)
    hidden = kan_matched_hidden(features, act_dim, kan_head_num_parameters(features, act_dim))
    mlp_head = MLP(features, (hidden,), act_dim)
    heads = timer(
        {"kan head": _module_step(kan_head, x), f"matched MLP head (h={hidden})": _module_step(mlp_head, x)}
    )
    out["heads"][key] = heads
    names = list(heads)
    say(
        f"  heads alone (features {features}): {names[0]} {kan_head.num_parameters()} params "
        f"{heads[names[0]]:.0f} us, {names[1]} {mlp_head.num_parameters()} params "
        f"{heads[names[1]]:.0f} us, ratio {heads[names[0]] / heads[names[1]]:.2f}"
    )

    z = (2.0 * torch.rand(batch, 16, generator=generator) - 1.0).requires_grad_(True)
    layers = {mode: KANLayer(16, act_dim, basis=mode) for mode in ("dense", "gather", "cox-de-boor")}
    kan_times = timer({m: _module_step(layer, z) for m, layer in layers.items()})
    out["kan_layer"][key] = kan_times
    say(
        "  KAN layer 16->{} alone: ".format(act_dim)
        + ", ".join(f"{m} {t:.0f} us ({t / kan_times['dense']:.2f}x)" for m, t in kan_times.items())
    )


def _rollout_table(
    out: dict,
    agents: int,
    batch: int,
    steps: int,
    generator: torch.Generator,
    timer: Callable[..., dict],
    say: Callable,
) -> None:
    """A rollout-sized forward of ``agents`` actors: :class:`BatchedActors` against a Python loop."""
    say(f"\nrollout forward (no grad): {agents} actors, batch {batch} each, BatchedActors (vmap) vs a loop")
    obs_dim, act_dim = USER_SHAPE
    obs = torch.rand(agents, batch, obs_dim, generator=generator)
    for kind in ACTOR_KINDS:
        actors = [make_actor(kind, obs_dim, act_dim) for _ in range(agents)]
        batched = BatchedActors(actors)

        def loop(actors=actors):
            with torch.no_grad():
                return torch.stack([a(obs[i]) for i, a in enumerate(actors)])

        times = timer({"batched": lambda b=batched: b(obs), "loop": loop, "refresh": batched.refresh}, steps)
        out["batched"][kind] = times
        say(
            f"  {kind:<16} batched {times['batched']:7.0f} us, loop {times['loop']:7.0f} us "
            f"({times['loop'] / times['batched']:.1f}x faster), refresh {times['refresh']:.0f} us"
        )


def bench_networks(
    batch: int = 320,
    steps: int = 40,
    rounds: int = 5,
    rollout_agents: int = 20,
    rollout_batch: int = 32,
    seed: int = 0,
    verbose: bool = True,
    clock: Callable[[], float] = time.perf_counter,
) -> dict:
    """Run every measurement on one thread; print the tables; return the numbers.

    ``clock``: see :func:`time_interleaved`.

    Returns a dict with ``"actors"`` {shape: {kind: us}}, ``"ratios"`` {shape: {kind: t/t_cnn}},
    ``"params"`` {shape: {kind: count}}, ``"heads"`` {shape: {name: us}}, ``"kan_layer"``
    {shape: {mode: us}}, ``"batched"`` {kind: {"batched": us, "loop": us}} and ``"pass"`` (the
    ckan/cnn time ratio is within :data:`CKAN_CNN_TIME_BOUND` at both shapes).
    """
    previous_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    out: dict = {"actors": {}, "ratios": {}, "params": {}, "heads": {}, "kan_layer": {}, "batched": {}}
    say = print if verbose else (lambda *a, **k: None)
    try:
        generator = torch.Generator().manual_seed(seed)
        torch.manual_seed(seed)
        clock_name = getattr(clock, "__name__", str(clock))
        say(
            f"networks benchmark: 1 thread, batch {batch}, forward + backward + Adam step, "
            f"fastest of {rounds} interleaved rounds of {steps} steps (microseconds per step, {clock_name})"
        )

        def timer(candidates: dict, n: int = steps) -> dict:  # every table: interleaved rounds, the fastest
            return time_interleaved(candidates, n, rounds, clock=clock)

        for label, (obs_dim, act_dim) in (("user", USER_SHAPE), ("uav", UAV_SHAPE)):
            _actor_tables(out, label, obs_dim, act_dim, batch, generator, timer, say)
        _rollout_table(out, rollout_agents, rollout_batch, max(steps // 4, 5), generator, timer, say)
        ratios = {key: r["ckan"] for key, r in out["ratios"].items()}
        out["pass"] = all(r <= CKAN_CNN_TIME_BOUND for r in ratios.values())
        say(
            "\nckan / cnn actor step: "
            + ", ".join(f"{k} {r:.2f}x" for k, r in ratios.items())
            + f" (bound {CKAN_CNN_TIME_BOUND}x): "
            + ("PASS" if out["pass"] else "FAIL")
        )
    finally:
        torch.set_num_threads(previous_threads)
    return out


if __name__ == "__main__":
    bench_networks()
