"""benchmarks/scale.py on a tiny grid: the scaled scenarios, the report, the figure."""

from __future__ import annotations

import json
import math

from benchmarks.large import critic_size
from benchmarks.scale import bench_scale, iteration_seconds, scaled_scenario


def test_scaled_scenarios_keep_the_users_density():
    paper, large = scaled_scenario(20, 5), scaled_scenario(200, 20)
    assert paper.area_x_m == paper.area_y_m == 1000.0 and (paper.num_users, paper.num_uavs) == (20, 5)
    density = [cfg.num_users / (cfg.area_x_m * cfg.area_y_m) for cfg in (paper, large)]
    assert math.isclose(density[0], density[1]) and large.num_uavs == 20


def test_the_benchmark_writes_its_report_and_figure(tmp_path):
    out = tmp_path / "bench_scale.json"
    rows = bench_scale(users=(4, 8), uavs=(2,), iterations=1, env_episodes=1, out=out)
    assert [(r["users"], r["uavs"], r["agents"]) for r in rows] == [(4, 2, 6), (8, 2, 10)]
    assert all(
        r["iteration_s"] == r["rollout_s"] + r["update_s"] > 0 and r["env_steps_per_s"] > 0 for r in rows
    )
    report = json.loads(out.read_text())
    assert report["rows"] == rows and report["settings"]["num_envs"] == 32
    assert out.with_suffix(".txt").read_text().count("K=") == 2
    assert out.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_critics_part_and_size_are_those_of_the_trainer():
    from mcs.agents.train import TrainingRun

    cfg = scaled_scenario(6, 2).replace(num_slots=4)
    times = iteration_seconds(cfg, iterations=1)
    assert 0 < times["critic_s"] < times["update_s"]
    trainer = TrainingRun("ckan-happo", cfg, episodes=32, num_envs=32).trainer
    size = critic_size(cfg)
    assert size == {
        "state_dim": trainer.critic.state_dim,
        "critic_parameters": trainer.critic.num_parameters(),
    }
    # every agent's critic reads the whole state: K + U heads of state_dim inputs, then the hidden layers
    assert trainer.critic.num_heads == 8 and size["critic_parameters"] > 8 * size["state_dim"] * 32
    # and is computed on the state's distinct quantities, which the buffer holds
    assert trainer.buffer.states.shape[-1] == trainer.critic.num_inputs < size["state_dim"]
