"""``python -m mcs train``: outputs, and resuming an interrupted run gives the uninterrupted result."""

import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mcs.__main__ import build_parser
from mcs.agents.happo import HAPPOConfig
from mcs.agents.policy import load_policy
from mcs.agents.train import PAPER_EPISODES
from mcs.envs.vector_env import VectorUAVMCS
from mcs.experiments import overrides
from mcs.experiments.overrides import parse_overrides
from mcs.model.config import ScenarioConfig

ROOT = Path(__file__).resolve().parent.parent
TINY = ["--set", "num_users=3", "--set", "num_uavs=2", "--set", "num_slots=5"]


def command(out: Path, episodes: int, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "mcs",
        "train",
        "--algo",
        "mlp-happo",
        "--episodes",
        str(episodes),
        "--seed",
        "4",
        "--num-envs",
        "4",
        "--out",
        str(out),
        "--no-progress",
        *TINY,
        *extra,
    ]


def run(out: Path, episodes: int, *extra: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        command(out, episodes, *extra), cwd=ROOT, env=env, capture_output=True, text=True, timeout=120
    )


def curves(out: Path) -> dict:
    return json.loads((out / "curves.json").read_text())["curves"]


def actions(out: Path):
    policy = load_policy(out / "policy.pt")
    cfg = ScenarioConfig(num_users=3, num_uavs=2, num_slots=5)
    env = VectorUAVMCS(cfg, num_envs=2, seed=1)
    return policy.act(*env.reset(seed=1))


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("full")
    result = run(out, 96)
    assert result.returncode == 0, result.stderr
    return out


def test_outputs(uninterrupted):
    assert {p.name for p in uninterrupted.iterdir()} == {
        "config.json",
        "curves.json",
        "checkpoint.pt",
        "policy.pt",
    }
    config = json.loads((uninterrupted / "config.json").read_text())
    assert config["algo"] == "mlp-happo" and config["seed"] == 4 and config["episodes"] == 96
    assert config["scenario"]["num_users"] == 3 and config["config"]["num_envs"] == 4
    data = curves(uninterrupted)
    assert set(data) == {"user_reward", "uav_reward", "processed_mbit", "objective_mbit", "violation_rate"}
    assert all(len(values) == 96 for values in data.values())
    assert not list(uninterrupted.glob(".*.tmp"))


def test_rerun_with_more_episodes_resumes_and_matches(tmp_path, uninterrupted):
    first = run(tmp_path, 20)  # 5 iterations, then stop
    assert first.returncode == 0, first.stderr
    assert len(curves(tmp_path)["processed_mbit"]) == 20
    second = run(tmp_path, 96)
    assert second.returncode == 0, second.stderr
    assert "resuming" in second.stderr and "from iteration 5" in second.stderr
    for name, values in curves(uninterrupted).items():
        np.testing.assert_array_equal(curves(tmp_path)[name], values, err_msg=name)
    for a, b in zip(actions(tmp_path), actions(uninterrupted), strict=True):
        np.testing.assert_array_equal(a, b)


def test_killed_run_resumes_from_its_checkpoint_and_matches(tmp_path, uninterrupted):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    process = subprocess.Popen(
        command(tmp_path, 96, "--checkpoint-every", "1"),
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and process.poll() is None:
        path = tmp_path / "curves.json"
        if path.exists() and json.loads(path.read_text())["iteration"] >= 3:
            break
        time.sleep(0.005)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert process.returncode == -signal.SIGKILL, "the run finished before it could be killed"
    done = json.loads((tmp_path / "curves.json").read_text())["iteration"]
    assert 3 <= done < 24
    resumed = run(tmp_path, 96)
    assert resumed.returncode == 0, resumed.stderr
    assert "resuming" in resumed.stderr
    for name, values in curves(uninterrupted).items():
        np.testing.assert_array_equal(curves(tmp_path)[name], values, err_msg=name)
    for a, b in zip(actions(tmp_path), actions(uninterrupted), strict=True):
        np.testing.assert_array_equal(a, b)


def test_ctrl_c_finishes_the_iteration_saves_and_the_resumed_run_matches(tmp_path, uninterrupted):
    """SIGINT lands wherever it lands, mostly inside an iteration: the run finishes that iteration,
    saves it, exits with 130, and the run resumed from that checkpoint is the uninterrupted one."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    process = subprocess.Popen(
        command(tmp_path, 96, "--checkpoint-every", "1"),
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and process.poll() is None:
        path = tmp_path / "curves.json"
        if path.exists() and json.loads(path.read_text())["iteration"] >= 2:
            break
        time.sleep(0.005)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    done = int(re.search(r"interrupted at iteration (\d+)", stderr).group(1))
    assert json.loads((tmp_path / "curves.json").read_text())["iteration"] == done < 24  # saved at the stop
    resumed = run(tmp_path, 96)
    assert resumed.returncode == 0 and f"from iteration {done}" in resumed.stderr, resumed.stderr
    for name, values in curves(uninterrupted).items():
        np.testing.assert_array_equal(curves(tmp_path)[name], values, err_msg=name)
    for a, b in zip(actions(tmp_path), actions(uninterrupted), strict=True):
        np.testing.assert_array_equal(a, b)


def test_resume_refuses_a_different_configuration(uninterrupted):
    before = (uninterrupted / "checkpoint.pt").read_bytes()
    other = run(uninterrupted, 96, "--set", "clip_eps=0.1")
    assert (
        other.returncode == 2
        and "different run: config.clip_eps: 0.2 in the checkpoint, 0.1 now" in other.stderr
    )
    assert len(other.stderr) < 300  # the differing field only, not two whole configurations
    assert (uninterrupted / "checkpoint.pt").read_bytes() == before
    files = {
        name: (uninterrupted / name).read_bytes() for name in ("config.json", "curves.json", "policy.pt")
    }
    fewer = run(uninterrupted, 8)
    assert fewer.returncode == 2 and "more than the 8 asked for" in fewer.stderr
    assert {name: (uninterrupted / name).read_bytes() for name in files} == files  # nothing rewritten


def test_parse_overrides():
    happo, scenario = parse_overrides(
        [
            "happo.per_type.uav.actor_lr=3e-4",
            "num_uavs=3",
            "critic_hidden=[32, 32]",
            "scenario.user_energy_budget_j=[0.1, 0.3]",
            "critic=shared",
        ]
    )
    assert happo == {"per_type.uav.actor_lr": 3e-4, "critic_hidden": [32, 32], "critic": "shared"}
    assert scenario == {"num_uavs": 3, "user_energy_budget_j": (0.1, 0.3)}
    with pytest.raises(ValueError, match="no_such_field"):
        parse_overrides(["no_such_field=1"])
    with pytest.raises(ValueError, match="key=value"):
        parse_overrides(["actor_lr"])
    with pytest.raises(
        ValueError, match=r"--set share_actor_types: a tuple is written as a JSON list.*got 'user'"
    ):
        parse_overrides(["share_actor_types=user"])
    assert parse_overrides(['share_actor_types=["user"]'])[0] == {"share_actor_types": ["user"]}
    # the users' actors' relative features and the environment's have a name each
    assert parse_overrides(["actor_relative_features=false", "user_relative_features=true"]) == (
        {"actor_relative_features": False},
        {"user_relative_features": True},
    )


def test_the_configurations_share_no_field_name_and_one_they_shared_would_need_its_prefix(monkeypatch):
    happo = {f.name for f in dataclasses.fields(HAPPOConfig)}
    assert happo & {f.name for f in dataclasses.fields(ScenarioConfig)} == set()

    @dataclasses.dataclass
    class Shared:
        actor_lr: float = 1.0

    monkeypatch.setattr(overrides, "ScenarioConfig", Shared)
    with pytest.raises(ValueError, match=r"--set actor_lr: both a HAPPOConfig and a ScenarioConfig field"):
        parse_overrides(["actor_lr=0.1"])
    assert parse_overrides(["scenario.actor_lr=0.1"]) == ({}, {"actor_lr": 0.1})


def test_parse_overrides_of_the_settings_per_agent_type():
    happo, _ = parse_overrides(
        ["per_type.scout.gamma=0", "actor_lr_users=1e-2", 'per_type={"uav": {"gamma": 0.5}}']
    )
    assert happo == {"per_type.scout.gamma": 0, "actor_lr_users": 1e-2, "per_type": {"uav": {"gamma": 0.5}}}
    # one setting under two names (the older spelling and the new one) says which
    with pytest.raises(
        ValueError,
        match=r"--set per_type.user.gamma: gamma_users sets the same setting "
        r"\(gamma of agent type 'user'\)",
    ):
        parse_overrides(["gamma_users=0.1", "happo.per_type.user.gamma=0.2"])
    with pytest.raises(
        ValueError,
        match=r"--set 'per_type.user': one setting per agent type is written "
        r"per_type.<agent type>.<setting>",
    ):
        parse_overrides(["per_type.user=0.5"])
    with pytest.raises(ValueError, match=r"--set per_type: a mapping is written as a JSON object"):
        parse_overrides(["per_type=uav"])


def test_train_help_shows_every_default():
    text = " ".join(build_parser()._subparsers._group_actions[0].choices["train"].format_help().split())
    for option, default in (
        ("--episodes", PAPER_EPISODES),
        ("--seed", 0),
        ("--num-envs", None),
        ("--algo", "ckan-happo"),
    ):
        assert re.search(rf"{option} \S+ .*?\(default: {default}\)", text), option


def test_a_setting_with_no_effect_is_refused_by_name(tmp_path):
    result = run(tmp_path / "run", 8, "--set", "gamma=0.5")
    assert result.returncode == 2
    assert (
        "HAPPOConfig.gamma = 0.5 has no effect" in result.stderr
        and "per_type.user.gamma = 0.0" in result.stderr
    )
    assert not (tmp_path / "run" / "policy.pt").exists()
