"""Shared fixtures of the test suite."""

import pytest
import torch


@pytest.fixture(autouse=True)
def one_thread():
    """One intra-op torch thread in every test: results do not depend on the thread count, and on a
    shared 2-core machine OpenMP spinning would otherwise cost seconds per test."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


# Module fixtures that train or run a sweep (over ~10 s to set up): every test that uses one is slow.
SLOW_FIXTURES = {"smoke_results", "smoke_folder", "trained", "uninterrupted"}


def pytest_collection_modifyitems(items):
    """Mark ``slow`` each test that trains through one of SLOW_FIXTURES (``pytest -m "not slow"`` leaves
    them out; ``make unit`` runs everything)."""
    for item in items:
        if SLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)
