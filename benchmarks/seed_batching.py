"""Seed batching on a CPU core: ``python -m benchmarks.seed_batching [--out FILE.json]``.

Training S runs of one method in one process pays off only if one network call for all S copies (the
copies' parameters stacked, ``torch.func.vmap`` over ``functional_call``, as
``mcs.agents.networks.BatchedActors`` does for the rollouts) is much cheaper than S calls. This
benchmark measures exactly that, side by side in one run on one torch thread: for each actor kind of
the figures, at the sizes the figures' runs train, at the rollout's and at the update's
batch sizes of the default scenario, one forward-and-backward pass of the actors' log-probability for
S = 5 copies, as a loop over the copies and as one vmapped call, and how far the vmapped gradients are
from the loop's (batched kernels change the round-off); and a profile of one CKAN user-actor pass at the
update's batch: the torch operations that take its time.
"""

from __future__ import annotations

import argparse
import copy
import time
from pathlib import Path

import torch
from torch.func import functional_call, grad, stack_module_state, vmap

from mcs.agents.happo import HAPPOConfig
from mcs.agents.networks import make_actor
from mcs.core.timing import time_interleaved

COPIES = 5
# (agent type, observation size, action size, rollout batch, update batch) of the default scenario:
# 20 users and 5 UAVs, 32 environments, 20 slots (see the training benchmark's report).
SHAPES = (("user", 35, 7, 20 * 32, 20 * 32 * 20), ("uav", 76, 43, 5 * 32, 32 * 20))
KINDS = ("ckan", "cnn", "mlp")
TRAINED = HAPPOConfig().actor_config()  # the actors' sizes of the figures' runs, not the networks' defaults
DEFAULT_OUT = Path(__file__).resolve().parent.parent / "book" / "results" / "bench_seed_batching.json"


class _MeanLogProb(torch.nn.Module):
    """``actor.log_prob(obs, actions).mean()`` as a module's forward, so that ``functional_call`` runs
    the actor's own log-probability with stacked parameters."""

    def __init__(self, actor: torch.nn.Module):
        super().__init__()
        self.actor = actor

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return self.actor.log_prob(obs, actions).mean()


def measure(kind: str, obs_dim: int, act_dim: int, batch: int, rounds: int = 3) -> dict:
    """Loop and vmap times (ms) of one forward-and-backward pass over COPIES actors, and their gap."""
    torch.manual_seed(0)
    actors = [make_actor(kind, obs_dim, act_dim, TRAINED) for _ in range(COPIES)]
    obs, actions = torch.randn(COPIES, batch, obs_dim), torch.randn(COPIES, batch, act_dim)

    def loop():
        for actor, o, a in zip(actors, obs, actions, strict=True):
            actor.zero_grad()
            actor.log_prob(o, a).mean().backward()

    params, buffers = stack_module_state([_MeanLogProb(actor) for actor in actors])
    template = copy.deepcopy(_MeanLogProb(actors[0])).to("meta")
    batched_grad = vmap(grad(lambda p, b, o, a: functional_call(template, (p, b), (o, a))))
    times = time_interleaved(
        {"loop": loop, "vmap": lambda: batched_grad(params, buffers, obs, actions)},
        steps=1,
        rounds=rounds,
        warmup=1,
        clock=time.process_time,
    )
    loop()
    stacked = batched_grad(params, buffers, obs, actions)
    gap = max(
        (stacked[f"actor.{name}"][i] - p.grad).abs().max().item()
        for i, actor in enumerate(actors)
        for name, p in actor.named_parameters()
    )
    return {
        "kind": kind,
        "obs_dim": obs_dim,
        "act_dim": act_dim,
        "batch": batch,
        "loop_ms": times["loop"] / 1e3,
        "vmap_ms": times["vmap"] / 1e3,
        "vmap_over_loop": times["vmap"] / times["loop"],
        "max_gradient_gap": gap,
    }


def profile_pass(kind: str = "ckan", top: int = 5, repeats: int = 3) -> list[dict]:
    """The ``top`` torch operations by their own CPU time in the forward-and-backward pass of one user
    actor at the update's batch, each with its share of the pass's total."""
    from torch.profiler import ProfilerActivity, profile

    _, obs_dim, act_dim, _, batch = SHAPES[0]
    torch.manual_seed(0)
    actor = make_actor(kind, obs_dim, act_dim, TRAINED)
    obs, actions = torch.randn(batch, obs_dim), torch.randn(batch, act_dim)

    def one_pass():
        actor.zero_grad()
        actor.log_prob(obs, actions).mean().backward()

    one_pass()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(repeats):
            one_pass()
    events = [e for e in prof.key_averages() if e.key.startswith("aten::")]
    total = sum(e.self_cpu_time_total for e in prof.key_averages())
    events.sort(key=lambda e: e.self_cpu_time_total, reverse=True)
    return [{"op": e.key, "share": e.self_cpu_time_total / total} for e in events[:top]]


def bench_seed_batching(out: Path | None = DEFAULT_OUT, rounds: int = 3) -> list[dict]:
    torch.set_num_threads(1)
    rows = []
    lines = [
        f"{COPIES} copies of each actor, one forward-and-backward pass, 1 torch thread "
        f"(CPU time, fastest of {rounds} interleaved rounds)"
    ]
    for agent, obs_dim, act_dim, rollout, update in SHAPES:
        for phase, batch in (("rollout", rollout), ("update", update)):
            for kind in KINDS:
                row = {"agent": agent, "phase": phase, **measure(kind, obs_dim, act_dim, batch, rounds)}
                rows.append(row)
                lines.append(
                    f"{agent:4s} {phase:7s} batch {batch:6d} {kind:4s}: loop {row['loop_ms']:8.1f} ms, "
                    f"vmap {row['vmap_ms']:8.1f} ms (x {row['vmap_over_loop']:.2f}), "
                    f"largest gradient gap {row['max_gradient_gap']:.1e}"
                )
    profile_rows = profile_pass()
    lines.append(
        "profile of one CKAN user-actor pass at the update's batch (own CPU time): "
        + ", ".join(f"{row['op']} {100 * row['share']:.0f}%" for row in profile_rows)
    )
    print("\n".join(lines))
    if out is not None:
        from mcs.experiments import write_report

        write_report(out, {"copies": COPIES, "rounds": rounds, "rows": rows, "profile": profile_rows}, lines)
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="report file (.json; a .txt beside it)")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args(argv)
    bench_seed_batching(args.out, args.rounds)


if __name__ == "__main__":
    main()
