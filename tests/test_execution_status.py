"""The execution-status page (``book/execution_status.md``) is current.

``scripts/execute_notebooks.py`` (``make notebooks``) records every notebook it executes in
``book/execution_status.json`` and renders the page from that file. These tests require that the
JSON file and the page list exactly the notebooks of ``notebooks/``, in the order of ``_toc.yml``;
that the page is what the script renders from the JSON file (nobody edits it by hand); and that the
recorded versions of numpy, torch, stable-baselines3 and jupyter-book are the installed ones, and
Python the installed feature release (3.11; CI's patch release may differ), so a version bump
without ``make notebooks`` fails. The machine is not compared (CI runs elsewhere).
The other tests show that each of these checks can fail, and run the kernel probe that decides
whether a notebook trains.
"""

from __future__ import annotations

import copy
import importlib.util
import json
import platform
from importlib.metadata import version
from pathlib import Path

import nbformat
import pytest

from mcs.core.kernels import kernel_info

REPO_ROOT = Path(__file__).resolve().parent.parent
SCRIPT = REPO_ROOT / "scripts" / "execute_notebooks.py"
STATUS_JSON = REPO_ROOT / "book" / "execution_status.json"
STATUS_PAGE = REPO_ROOT / "book" / "execution_status.md"
RUN_MAKE_NOTEBOOKS = "run `make notebooks`"


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("execute_notebooks", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def installed() -> dict:
    """The installed versions, read here rather than through the script."""
    return {
        "python": platform.python_version(),
        "numpy": version("numpy"),
        "torch": version("torch"),
        "stable-baselines3": version("stable-baselines3"),
        "jupyter-book": version("jupyter-book"),
    }


@pytest.fixture(scope="module")
def status() -> dict:
    return json.loads(STATUS_JSON.read_text())


@pytest.fixture(scope="module")
def page() -> str:
    return STATUS_PAGE.read_text()


@pytest.fixture(scope="module")
def toc_notebooks(script) -> list[str]:
    """The notebooks that _toc.yml lists, in its order."""
    return [f + ".ipynb" for f in script.toc_files() if f.startswith("notebooks/")]


@pytest.fixture(scope="module")
def notebooks(toc_notebooks) -> list[str]:
    """Every notebooks/*.ipynb, in the order of _toc.yml (a notebook it does not list fails below)."""
    present = {p.relative_to(REPO_ROOT).as_posix() for p in (REPO_ROOT / "notebooks").glob("*.ipynb")}
    assert present <= set(toc_notebooks), (
        f"notebooks missing from _toc.yml: {sorted(present - set(toc_notebooks))}"
    )
    return [n for n in toc_notebooks if n in present]


def problems(script, status, page, notebooks, installed, toc_notebooks=None):
    return script.status_problems(status, page, notebooks, installed, toc_notebooks)


def test_status_is_current(script, status, page, notebooks, installed, toc_notebooks):
    found = problems(script, status, page, notebooks, installed, toc_notebooks)
    assert not found, "the execution-status page is not current:\n" + "\n".join(found)


def test_json_and_page_list_the_notebooks_in_toc_order(status, page, notebooks):
    assert [e["notebook"] for e in status["notebooks"]] == notebooks
    linked = [
        line.split("`")[1].lstrip("/") + ".ipynb" for line in page.splitlines() if line.startswith("| {doc}")
    ]
    assert linked == notebooks


def test_recorded_versions_are_installed(status, installed):
    """The packages exactly; Python by its feature release (3.11), as CI's patch release may differ."""
    for entry in status["notebooks"]:
        recorded = dict(entry["versions"], python=".".join(entry["versions"]["python"].split(".")[:2]))
        expected = dict(installed, python=".".join(installed["python"].split(".")[:2]))
        assert recorded == expected, (
            f"{entry['notebook']} was executed with {entry['versions']}, the environment has {installed}: "
            f"{RUN_MAKE_NOTEBOOKS}"
        )


def test_trains_agrees_with_the_optimizer_steps(status):
    for entry in status["notebooks"]:
        assert entry["trains"] == bool(entry["optimizer_steps"])
        assert all(isinstance(n, int) and n > 0 for n in entry["optimizer_steps"].values())


def test_a_missing_notebook_is_reported(script, status, notebooks, installed):
    doctored = copy.deepcopy(status)
    dropped = doctored["notebooks"].pop(1)["notebook"]
    found = problems(script, doctored, script.render(doctored), notebooks, installed)
    assert any(dropped in p and "has no entry" in p and RUN_MAKE_NOTEBOOKS in p for p in found), found


def test_an_extra_notebook_is_reported(script, status, notebooks, installed):
    doctored = copy.deepcopy(status)
    extra = dict(doctored["notebooks"][0], notebook="notebooks/99_gone.ipynb")
    doctored["notebooks"].append(extra)
    found = problems(script, doctored, script.render(doctored), notebooks, installed)
    assert any("notebooks/99_gone.ipynb" in p and "not a notebook" in p for p in found), found


def test_another_order_is_reported(script, status, notebooks, installed):
    doctored = copy.deepcopy(status)
    doctored["notebooks"][0], doctored["notebooks"][1] = doctored["notebooks"][1], doctored["notebooks"][0]
    found = problems(script, doctored, script.render(doctored), notebooks, installed)
    assert any("order of _toc.yml" in p for p in found), found


def test_another_numpy_version_is_reported(script, status, page, notebooks, installed):
    other = dict(installed, numpy="1.26.4")
    found = problems(script, status, page, notebooks, other)
    assert len(found) == len(status["notebooks"]), found
    assert all("numpy" in p and "1.26.4" in p and RUN_MAKE_NOTEBOOKS in p for p in found), found


def test_another_python_feature_release_is_reported_but_not_a_patch_release(
    script, status, page, notebooks, installed
):
    major, minor = installed["python"].split(".")[:2]
    other = dict(installed, python=f"{major}.{int(minor) + 1}.0")
    found = problems(script, status, page, notebooks, other)
    assert len(found) == len(status["notebooks"]) and all("python" in p for p in found), found
    assert not problems(script, status, page, notebooks, dict(installed, python=f"{major}.{minor}.99"))


def test_a_hand_edited_page_is_reported(script, status, page, notebooks, installed):
    found = problems(script, status, page.replace("| no |", "| yes |", 1), notebooks, installed)
    assert any("renders from" in p and "by hand" in p for p in found), found


def test_a_notebook_missing_from_the_toc_is_reported(script, status, page, notebooks, installed):
    found = problems(script, status, page, notebooks, installed, toc_notebooks=notebooks[:-1])
    assert found == [f"{notebooks[-1]} is not listed in _toc.yml"]


def test_the_machine_is_not_compared_and_several_are_listed(script, status, notebooks, installed):
    doctored = copy.deepcopy(status)
    doctored["notebooks"][-1]["machine"] = {"cpu": "Another CPU", "cores": 64, "system": "Linux aarch64"}
    page = script.render(doctored)
    assert not problems(script, doctored, page, notebooks, installed)
    assert "| Environment |" in page and "Environment B:" in page and "Another CPU, 64 cores" in page
    doctored["notebooks"][-1]["machine"]["kernels"] = {"torch": "AVX512", "numpy": []}
    assert (
        "- kernels: PyTorch AVX512, NumPy baseline only ({ref}`what they change <bitwise-where>`)"
        in script.render(doctored)
    )
    if len({json.dumps([e["machine"], e["versions"]]) for e in status["notebooks"]}) == 1:
        assert "| Environment |" not in script.render(status)  # one environment: no column for it


def test_the_machine_names_the_kernels_it_runs(script):
    info = kernel_info()
    assert script.machine()["kernels"] == {
        "torch": info["torch_cpu_capability"],
        "numpy": info["numpy_dispatch"],
    }


def test_a_subset_run_keeps_the_other_entries(script, status, notebooks, tmp_path):
    json_path, page_path = tmp_path / "status.json", tmp_path / "status.md"
    json_path.write_text(json.dumps(status))
    rerun = dict(status["notebooks"][2], wall_s=1234.5, executed="2030-01-01T00:00:00+00:00")
    merged = script.record_status([rerun], json_path, page_path, notebooks=notebooks)
    assert json.loads(json_path.read_text()) == merged
    assert [e["notebook"] for e in merged["notebooks"]] == notebooks
    for index, (old, new) in enumerate(zip(status["notebooks"], merged["notebooks"], strict=True)):
        assert new == (rerun if index == 2 else old)
    assert page_path.read_text() == script.render(merged)
    assert "| 1234 |" in page_path.read_text() or "| 1235 |" in page_path.read_text()
    # a notebook that no longer exists loses its entry; one never run is simply absent
    fewer = script.record_status([], json_path, page_path, notebooks=notebooks[:-1] + ["notebooks/new.ipynb"])
    assert [e["notebook"] for e in fewer["notebooks"]] == notebooks[:-1]


def test_the_probe_counts_optimizer_steps_and_leaves_the_notebook_alone(script, tmp_path):
    """One small notebook through the script's own execution: torch imported and trained in one cell."""
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_markdown_cell("# A tiny notebook"),
        nbformat.v4.new_code_cell(
            "import torch\n"
            "layer = torch.nn.Linear(2, 1)\n"
            "optimiser = torch.optim.SGD(layer.parameters(), lr=0.1)\n"
            "for _ in range(3):\n"
            "    optimiser.zero_grad()\n"
            "    layer(torch.ones(1, 2)).sum().backward()\n"
            "    optimiser.step()\n"
            "print(sorted(name for name in dir() if 'mcs' in name))"
        ),
        nbformat.v4.new_code_cell("print(1 + 1)"),
    ]
    path = tmp_path / "tiny.ipynb"
    nbformat.write(nb, path)
    kernel_dirs = script.write_private_kernelspec(tmp_path / "spec")
    executed, measured = script.run_notebook(path, kernel_dirs, timeout_s=300)
    assert measured["optimizer_steps"] == {"SGD": 3}
    assert measured["wall_s"] > 0 and measured["cpu_s"] > 0
    code = [c for c in executed.cells if c.cell_type == "code"]
    assert [c.execution_count for c in code] == [1, 2]  # the probe used no execution count
    assert [c.outputs[0]["text"] for c in code] == ["[]\n", "2\n"]  # and left no name behind
    assert script.notebook_title(executed) == "A tiny notebook"
    assert script.status_key(path) is None  # a notebook outside notebooks/ gets no status entry
