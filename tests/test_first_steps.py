"""The README's "First steps" script runs as printed, in a fresh process, and does what it says.

The script is the workflow of chapter 0 (build and step the environment, train, save and reload,
compare with the baselines, draw, change the scenario and train again). The test takes it from the
README verbatim, runs it in an empty folder, and checks its files and its printed comparison against
the API: the trained policy it saved, evaluated here, gives the numbers the script printed.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import mcs
from mcs.reports.table import interval_to_its_precision

pytestmark = pytest.mark.slow  # runs the README's script: a training run and its evaluation

README = Path(__file__).resolve().parent.parent / "README.md"


def first_steps_script() -> str:
    text = README.read_text()
    section = text[text.index("## First steps") :]
    section = section[: section.index("\n## ", 1)]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1, "the README's First steps section must hold exactly one python block"
    return blocks[0]


def test_the_readme_first_steps_script_runs_and_its_numbers_are_the_apis(tmp_path):
    script = tmp_path / "first_steps.py"
    script.write_text(first_steps_script())
    env = {**os.environ, "MPLBACKEND": "Agg"}
    done = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert not done.stderr.strip(), done.stderr[-3000:]  # no warning either
    out = tmp_path / "first-steps"
    for name in ("ckan/policy.pt", "ckan.png", "ckan-u3/policy.pt"):
        assert (out / name).is_file(), name
    assert re.search(r"one random slot: \d+\.\d Mbit processed", done.stdout)
    tables = done.stdout.split("16 episodes from seed")[1:]
    assert len(tables) == 2 and "K=20, U=5" in tables[0] and "K=20, U=3" in tables[1]
    for folder, table in (("ckan", tables[0]), ("ckan-u3", tables[1])):
        policy = mcs.load_policy(out / folder / "policy.pt")
        score = mcs.evaluate_policy(policy, episodes=16)  # the policy's own scenario
        row = next(line for line in table.splitlines() if line.startswith(folder + " "))
        shown = interval_to_its_precision(score["processed_mbit_mean"], score["processed_mbit_ci95"])
        assert shown in row, (row, shown)
        assert "heuristic" in table and "random" in table
