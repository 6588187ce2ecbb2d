"""The notation page's *in `mcs`* column names what the code calls each symbol: every configuration
field, package path, environment attribute and ``info`` key it lists exists under exactly that name."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import numpy as np
import pytest

from mcs.envs.pettingzoo_env import UAVMCSEnv
from mcs.envs.vector_env import VectorUAVMCS
from mcs.model.config import ScenarioConfig

PAGE = Path(__file__).resolve().parent.parent / "book" / "notation.md"


def code_names() -> list[str]:
    """Every backticked name of the last column of the page's tables."""
    names = []
    for line in PAGE.read_text().splitlines():
        if not line.startswith("|") or line.startswith("|---"):
            continue
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if cells[0] != "symbol":
            names += re.findall(r"`([^`]+)`", cells[-1])
    return names


def _resolve(dotted: str):
    """The object at ``mcs.a.b.c``: the longest importable module, then attributes."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attr in parts[cut:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(dotted)


@pytest.fixture(scope="module")
def stepped():
    env = VectorUAVMCS(ScenarioConfig(), num_envs=2, seed=0)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    cfg = env.cfg
    step = env.step(
        rng.uniform(-1, 1, (2, cfg.num_users, env.user_action_dim)).astype(np.float32),
        rng.uniform(-1, 1, (2, cfg.num_uavs, env.uav_action_dim)).astype(np.float32),
    )
    return env, step


def test_the_page_lists_code_names():
    names = code_names()
    assert len(names) > 100 and sum(n.startswith("cfg.") for n in names) > 40


def test_every_configuration_field_and_package_path_exists():
    cfg = ScenarioConfig()
    for name in code_names():
        for token in re.findall(r"\b(cfg\.\w+|mcs(?:\.\w+)+)", name):
            if token.startswith("cfg."):
                assert hasattr(cfg, token.removeprefix("cfg.")), (
                    f"book/notation.md names {token}, which ScenarioConfig lacks"
                )
            else:
                _resolve(token)  # raises for a name that moved or was renamed


def test_every_environment_attribute_and_info_key_exists(stepped):
    env, step = stepped
    owners = {"VectorUAVMCS": env, "VectorStep": step, "UAVMCSEnv": UAVMCSEnv(ScenarioConfig())}
    checked = 0
    for name in code_names():
        for key in re.findall(r'info\["(\w+)"\]', name):
            assert key in step.info, f"book/notation.md names info[{key!r}], which a step does not report"
            checked += 1
        for owner, attr in re.findall(r"\b(VectorUAVMCS|VectorStep|UAVMCSEnv)\.(\w+)", name):
            assert hasattr(owners[owner], attr), (
                f"book/notation.md names {owner}.{attr}, which does not exist"
            )
            checked += 1
    assert checked >= 10
