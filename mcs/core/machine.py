"""What machine this is, for the records that say where a result was made.

Standard library only, so that ``scripts/execute_notebooks.py`` can load it without importing the
package (and torch). :mod:`mcs.core.kernels` adds what the libraries themselves report.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path

#: The CPU flags that decide which kernels PyTorch (with MKL and oneDNN inside it) and NumPy pick at run time.
KERNEL_CPU_FLAGS = (
    "avx2",
    "fma",
    "avx512f",
    "avx512bw",
    "avx512vl",
    "avx512_vnni",
    "avx512_bf16",
    "amx_tile",
)
#: The variables that force lower kernels than the CPU offers (the reproducibility page lists their values).
FORCING_VARIABLES = (
    "ATEN_CPU_CAPABILITY",
    "MKL_ENABLE_INSTRUCTIONS",
    "ONEDNN_MAX_CPU_ISA",
    "NPY_DISABLE_CPU_FEATURES",
)


def _cpuinfo_field(name: str) -> str | None:
    """The value of the first ``name`` line of /proc/cpuinfo, or None where there is no such file or line."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.split(":", 1)[0].strip() == name:
                return " ".join(line.split(":", 1)[1].split())
    except OSError:
        pass
    return None


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo where there is one, else what ``platform`` knows)."""
    return _cpuinfo_field("model name") or platform.processor() or platform.machine() or "unknown CPU"


def cpu_flags() -> list[str] | None:
    """Those of :data:`~mcs.core.machine.KERNEL_CPU_FLAGS` the CPU has, in that order; None where
    /proc/cpuinfo says nothing."""
    flags = _cpuinfo_field("flags")
    if flags is None:
        return None
    present = set(flags.split())
    return [flag for flag in KERNEL_CPU_FLAGS if flag in present]


def forced_kernels() -> dict[str, str]:
    """The :data:`~mcs.core.machine.FORCING_VARIABLES` set in this process's environment, with their
    values."""
    return {name: os.environ[name] for name in FORCING_VARIABLES if os.environ.get(name)}


#: The environment that forces each lower kernel level (NumPy's lists are comma-separated, so that the
#: assignments survive a shell's word splitting); `python -m mcs kernels --force LEVEL` prints them.
FORCED_ENVIRONMENTS = {
    "avx2": {
        "ATEN_CPU_CAPABILITY": "avx2",
        "MKL_ENABLE_INSTRUCTIONS": "AVX2",
        "ONEDNN_MAX_CPU_ISA": "AVX2",
        "NPY_DISABLE_CPU_FEATURES": "X86_V4,AVX512_ICL,AVX512_SPR",
    },
    "default": {
        "ATEN_CPU_CAPABILITY": "default",
        "MKL_ENABLE_INSTRUCTIONS": "SSE4_2",
        "ONEDNN_MAX_CPU_ISA": "SSE41",
        "NPY_DISABLE_CPU_FEATURES": "X86_V3,X86_V4,AVX512_ICL,AVX512_SPR",
    },
}


def forced_environment(level: str | None, base: dict[str, str] | None = None) -> dict[str, str]:
    """``base`` (this process's environment by default) without any forcing variable, and with those of
    ``level`` (a key of :data:`~mcs.core.machine.FORCED_ENVIRONMENTS`; None: unforced): the environment of a
    process that is to run that level's kernels."""
    if level is not None and level not in FORCED_ENVIRONMENTS:
        raise ValueError(f"level must be None or one of {sorted(FORCED_ENVIRONMENTS)}, got {level!r}")
    env = {k: v for k, v in (os.environ if base is None else base).items() if k not in FORCING_VARIABLES}
    return env | FORCED_ENVIRONMENTS.get(level, {})
