"""python -m mcs evaluate / compare, and the comparison that closes python -m mcs train."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from mcs.envs.evaluate import evaluate
from mcs.model.config import ScenarioConfig
from mcs.reports.runs import compare, load_run, run_label
from mcs.reports.table import interval_to_its_precision

ROOT = Path(__file__).resolve().parent.parent
TINY = ["--set", "num_users=3", "--set", "num_uavs=2", "--set", "num_slots=5"]


def mcs(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "mcs", *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300
    )


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "tiny"
    result = mcs(
        "train",
        "--algo",
        "mlp-happo",
        "--episodes",
        "8",
        "--num-envs",
        "4",
        "--out",
        str(out),
        "--no-progress",
        "--eval-episodes",
        "4",
        *TINY,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    return out, result.stdout


def test_train_closes_with_the_baselines_and_says_what_it_evaluated(trained):
    out, stdout = trained
    assert "4 episodes from seed 10000, K=3, U=2" in stdout
    lines = {line.split("  ")[0]: line for line in stdout.splitlines()}
    assert any(name.startswith("tiny (mlp-happo, seed 0)") for name in lines)
    assert "heuristic" in lines and "random" in lines
    assert "mean action" in stdout and "exploring policy" in stdout


def test_evaluate_prints_the_runs_numbers_in_its_own_scenario(trained):
    out, _ = trained
    result = mcs("evaluate", str(out), "--episodes", "3")
    assert result.returncode == 0, result.stderr
    policy = load_run(out)
    score = evaluate(policy, episodes=3)  # its own scenario: K=3, U=2
    expected = interval_to_its_precision(score["processed_mbit_mean"], score["processed_mbit_ci95"])
    assert expected in result.stdout and "K=3, U=2" in result.stdout
    wide = mcs("evaluate", str(out / "policy.pt"), "--episodes", "3", "--scenario", "area_x_m=3000")
    assert "K=3, U=2" in wide.stdout and expected not in wide.stdout
    missing = mcs("evaluate", str(out.parent / "nothing"))
    assert missing.returncode == 2 and "no trained policy at" in missing.stderr


def test_compare_pairs_each_run_with_the_heuristic(trained):
    out, _ = trained
    table = compare([out], heuristic=True, random=False, episodes=3)
    names = [row[0] for row in table.rows]
    assert names == [run_label(out), "heuristic"]
    assert table.rows[1][4] == "-" and "\u00b1" in table.rows[0][4]
    result = mcs("compare", str(out), str(out / "policy.pt"), "--heuristic", "--episodes", "3")
    assert result.returncode == 0 and result.stdout.count("tiny") >= 2
    with pytest.raises(ValueError, match="made for K=3 users and U=2 UAVs"):
        compare([out], overrides={"num_users": 4}, episodes=2)
    assert ScenarioConfig().num_users == 20


@pytest.mark.slow
def test_every_command_shows_its_defaults():
    for command in ("train", "evaluate", "compare", "plot", "render"):
        text = mcs(command, "--help").stdout
        assert "(default:" in text, command


def test_plot_and_render_write_their_pictures(trained, tmp_path):
    from PIL import Image

    from mcs.envs.render import episode_trace

    out, _ = trained
    plotted = mcs("plot", str(out), str(out), "--out", str(tmp_path / "curves.png"), "--window", "2")
    assert plotted.returncode == 0, plotted.stderr
    assert Image.open(tmp_path / "curves.png").size[0] > 300
    rendered = mcs("render", str(out), "--out", str(tmp_path / "episode.gif"), "--seed", "10001")
    assert rendered.returncode == 0, rendered.stderr
    trace = episode_trace(load_run(out), seed=10_001)
    assert f"{trace['processed_mbit'].sum():.1f} Mbit processed" in rendered.stdout
    with Image.open(tmp_path / "episode.gif") as gif:
        assert gif.n_frames == 5 + 1  # one frame per slot and the start
    assert trace["uav_xyz"].shape == (6, 2, 3) and trace["association"].shape == (5, 3)
    png = mcs("render", str(out), "--out", str(tmp_path / "episode.png"))
    assert png.returncode == 0 and (tmp_path / "episode.png").is_file()
    bad = mcs("render", str(out), "--out", str(tmp_path / "episode.jpg"))
    assert bad.returncode == 2 and "must end in .png or .gif" in bad.stderr
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind
