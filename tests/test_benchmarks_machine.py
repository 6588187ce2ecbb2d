"""The machine benchmark (benchmarks/machine.py) splits an update into its parts and counts their work."""

from __future__ import annotations

import pytest

from benchmarks.machine import PARTS, machine_peak, profile_update


def test_the_peak_is_a_positive_rate():
    assert machine_peak(size=128, repeats=2) > 1e8  # any machine of ours does 0.1 GFLOP/s


@pytest.mark.slow
def test_an_update_splits_into_its_parts_and_the_critics_do_counted_work():
    row = profile_update("mlp-happo", num_envs=2)
    parts = row["parts"]
    assert set(parts) == set(PARTS)
    assert sum(p["share"] for p in parts.values()) == pytest.approx(1.0)
    assert parts["actors"]["gflop"] > 0 and parts["critics"]["gflop"] > 0
    assert parts["actors"]["share"] > parts["rest"]["share"]
