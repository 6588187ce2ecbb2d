"""The three disjoint seed ranges: training streams, validation episodes, test episodes
(book: Modelling decisions, 'Training, validation and test seeds').

A seed here is the seed of one random stream: a training run of seed ``s`` draws all its
environments from ``PCG64(s)``, and an evaluation batch of seed ``b`` is
``VectorUAVMCS(cfg, num_envs, seed=b)`` (:func:`mcs.envs.evaluate.evaluation_batches`, whose seeds
:func:`mcs.envs.evaluate.batch_seeds` lists).

- **Training** seeds ``0 .. 9 999``: a job of seed ``s`` trains on stream ``s``.
- **Validation** seeds ``10 000 .. 19 999``: every tuning decision (the trainer's defaults, the SB3
  tuning, the heuristic's grid search) is scored here, never on a test episode.
- **Test** seeds ``20 000 .. 29 999``: every number the book reports. Every method at a scenario
  point, whatever its training seed, is scored on the same test episodes (common random numbers),
  so two methods compare paired by training seed on identical episodes.
"""

from __future__ import annotations

import numpy as np

from mcs.core.validation import is_int, is_integer

TRAINING_SEEDS = range(0, 10_000)
VALIDATION_SEEDS = range(10_000, 20_000)
TEST_SEEDS = range(20_000, 30_000)
VALIDATION_SEED = VALIDATION_SEEDS.start  # the first validation batch
TEST_SEED = TEST_SEEDS.start  # the first test batch
SEED_RANGES = {"training": TRAINING_SEEDS, "validation": VALIDATION_SEEDS, "test": TEST_SEEDS}


def check_seeds(kind: str, seeds) -> list[int]:
    """``seeds`` as a list of ints, or ``ValueError`` naming ``kind`` and the first seed outside its range."""
    if kind not in SEED_RANGES:
        raise ValueError(f"kind must be one of {tuple(SEED_RANGES)}, got {kind!r}")
    allowed = SEED_RANGES[kind]
    seeds = list(seeds)
    for seed in seeds:
        if not is_integer(seed) or seed not in allowed:
            raise ValueError(
                f"{kind} seed must be an integer in [{allowed.start}, {allowed.stop}), got {seed!r}"
            )
    return [int(seed) for seed in seeds]


def generator_state(rng) -> dict:
    """The state of the ``numpy`` PCG64 generator ``rng`` as plain ints and strings (what a checkpoint
    stores: ``torch.load(weights_only=True)`` reads it back, and :func:`restore_generator` continues the
    stream exactly)."""
    state = rng.bit_generator.state
    if state.get("bit_generator") != "PCG64":
        raise ValueError(f"only PCG64 generators can be saved, got {state.get('bit_generator')!r}")
    inner = state["state"]
    return {
        "bit_generator": "PCG64",
        "state": {"state": int(inner["state"]), "inc": int(inner["inc"])},
        "has_uint32": int(state["has_uint32"]),
        "uinteger": int(state["uinteger"]),
    }


def restore_generator(state: dict):
    """A new ``numpy`` generator in the state :func:`generator_state` gave; ``ValueError`` for anything
    else."""
    try:
        inner = state["state"]
        fields = (inner["state"], inner["inc"], state["has_uint32"], state["uinteger"])
        valid = state["bit_generator"] == "PCG64" and all(is_int(v) for v in fields)
    except (KeyError, TypeError):
        valid = False
    if not valid:
        raise ValueError(f"not the state of a PCG64 generator: {state!r}")
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": fields[0], "inc": fields[1]},
        "has_uint32": fields[2],
        "uinteger": fields[3],
    }
    return rng
