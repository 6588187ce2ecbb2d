"""The three seed ranges are disjoint, and a seed outside its range is refused by name."""

import pytest

from mcs.core.seeds import (
    SEED_RANGES,
    TEST_SEED,
    TEST_SEEDS,
    TRAINING_SEEDS,
    VALIDATION_SEED,
    VALIDATION_SEEDS,
    check_seeds,
)
from mcs.envs.evaluate import EVAL_SEED, batch_seeds
from mcs.experiments import make_job


def test_ranges_are_disjoint_and_ordered():
    ranges = list(SEED_RANGES.values())
    for a, b in zip(ranges, ranges[1:], strict=False):
        assert a.stop <= b.start
    assert not set(TRAINING_SEEDS) & set(VALIDATION_SEEDS)
    assert not set(VALIDATION_SEEDS) & set(TEST_SEEDS)
    assert VALIDATION_SEED in VALIDATION_SEEDS and TEST_SEED in TEST_SEEDS
    # the default evaluation is on validation episodes, never on the test episodes
    assert EVAL_SEED in VALIDATION_SEEDS


def test_batch_seeds_follow_the_evaluation_batches():
    assert batch_seeds(TEST_SEED, 64, None) == [TEST_SEED]
    assert batch_seeds(TEST_SEED, 130, None) == [TEST_SEED, TEST_SEED + 1, TEST_SEED + 2]
    assert batch_seeds(VALIDATION_SEED, 5, 2) == [VALIDATION_SEED, VALIDATION_SEED + 1, VALIDATION_SEED + 2]


def test_seeds_outside_their_range_are_refused():
    assert check_seeds("test", [TEST_SEED, TEST_SEED + 5]) == [TEST_SEED, TEST_SEED + 5]
    with pytest.raises(
        ValueError, match=r"validation seed must be an integer in \[10000, 20000\), got 20000"
    ):
        check_seeds("validation", [VALIDATION_SEED, 20_000])
    with pytest.raises(ValueError, match="training seed"):
        check_seeds("training", [True])
    with pytest.raises(ValueError, match="kind"):
        check_seeds("tuning", [0])
    # a job's seed is a training stream
    with pytest.raises(ValueError, match="training seed"):
        make_job("ckan-happo", VALIDATION_SEED, "smoke")
