"""What ``pip install .`` gives a reader: the package ``mcs`` with every sub-package, and nothing else."""

from __future__ import annotations

import tomllib
from pathlib import Path

from setuptools import find_packages

REPO = Path(__file__).resolve().parent.parent


def test_every_sub_package_of_mcs_and_nothing_else_is_installed():
    find = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]
    installed = set(find_packages(where=REPO, include=find["include"]))
    on_disk = {".".join(init.parent.relative_to(REPO).parts) for init in (REPO / "mcs").rglob("__init__.py")}
    assert installed == on_disk and "mcs" in installed
    assert not any(name.startswith(("benchmarks", "tests")) for name in installed)


def test_the_readme_layout_names_every_module_of_the_package():
    readme = (REPO / "README.md").read_text()
    layout = readme[readme.index("## Layout"):].split("```")[1]
    names = {path.name if path.name != "__init__.py" else f"{path.parent.name}/"
             for path in (REPO / "mcs").glob("*.py")} | {f"{init.parent.name}/" for init in (REPO / "mcs").glob("*/__init__.py")}
    words = set(layout.split())
    assert sorted(names - words - {"mcs/"}) == []
