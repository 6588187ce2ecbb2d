"""Where a result was made: the code's commit and the machine, as every record and every benchmark
report states them, and the writer of those reports."""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path

import numpy as np
import torch

from mcs.core.atomic import write_json_atomic, write_text_atomic
from mcs.core.kernels import kernel_info
from mcs.core.machine import cpu_model

REPO_ROOT = Path(__file__).resolve().parents[2]  # mcs/experiments/ -> the repository


def git_commit() -> str:
    """The current commit, with ``-dirty`` when the working tree has uncommitted changes."""
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=REPO_ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=REPO_ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return commit + ("-dirty" if dirty else "")


def machine_info() -> dict:
    """The CPU, the system, the versions and what decides the kernels
    (:func:`mcs.core.kernels.kernel_info`)."""
    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "numpy": np.__version__,
        "kernels": kernel_info(),
    }


def write_report(out: Path | str, data: dict, lines: list[str]) -> None:
    """A benchmark report, atomically: ``data`` after the commit and the machine (one torch thread) as
    JSON at ``out``, and the printed ``lines`` as the ``.txt`` file beside it."""
    out = Path(out)
    machine = machine_info()
    machine["kernels"]["threads"] = machine["threads"] = 1
    write_json_atomic(out, {"commit": git_commit(), "machine": machine, **data})
    write_text_atomic(out.with_suffix(".txt"), "\n".join(lines) + "\n")
