"""What ``pip install .`` gives a reader: the package ``mcs`` with every sub-package, and nothing else."""

from __future__ import annotations

import importlib
import pkgutil
import re
import tomllib
from pathlib import Path

from setuptools import find_packages

import mcs

REPO = Path(__file__).resolve().parent.parent


def test_every_sub_package_of_mcs_and_nothing_else_is_installed():
    find = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]
    installed = set(find_packages(where=REPO, include=find["include"]))
    on_disk = {".".join(init.parent.relative_to(REPO).parts) for init in (REPO / "mcs").rglob("__init__.py")}
    assert installed == on_disk and "mcs" in installed
    assert not any(name.startswith(("benchmarks", "tests")) for name in installed)


def _readme_blocks() -> list[str]:
    readme = (REPO / "README.md").read_text()
    return readme[readme.index("## Layout") : readme.index("## Continuous integration")].split("```")[1::2]


def test_the_readme_layout_names_every_module_of_the_package():
    words = {word.strip("(),;:") for word in _readme_blocks()[1].split()}
    # the modules of the package and of each wing; a wing's sub-package is named as a whole (networks/)
    modules = {path.name for pattern in ("*.py", "*/*.py") for path in (REPO / "mcs").glob(pattern)} - {
        "__init__.py"
    }
    packages = {f"{init.parent.name}/" for init in (REPO / "mcs").rglob("*/__init__.py")}
    assert sorted((modules | packages) - words) == []


def test_the_readme_picture_of_the_wings_is_the_contract_that_make_test_checks():
    contract = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"][0]
    assert contract["type"] == "layers" and contract["containers"] == ["mcs"] and contract["exhaustive"]
    drawn = [name for name in re.findall(r"\b(\w+)/", _readme_blocks()[0]) if name != "mcs"]
    listed = [name for layer in contract["layers"][1:] for name in layer.replace("|", " ").split()]
    assert drawn == listed  # the same wings, top to bottom (python -m mcs drawn above them)
    top_level = {path.stem for path in (REPO / "mcs").glob("*.py")} | {
        p.parent.name for p in (REPO / "mcs").glob("*/__init__.py")
    }
    assert top_level - {"__init__"} == set(listed) | {"__main__"} and len(top_level) <= 12


def test_every_name_a_package_exports_exists():
    names = ["mcs"] + [m.name for m in pkgutil.walk_packages(mcs.__path__, "mcs.") if m.ispkg]
    missing = {}
    for name in names:
        module = importlib.import_module(name)
        absent = [n for n in getattr(module, "__all__", ()) if not hasattr(module, n)]
        if absent:
            missing[name] = absent
    assert missing == {}
