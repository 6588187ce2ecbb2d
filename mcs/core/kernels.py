"""Which kernels computed a number, and how a number computed here is held against a committed one.

PyTorch (with MKL and oneDNN inside it) and NumPy choose their kernels at run time by the instruction
sets the CPU offers, so the same code with the same library builds takes its sums in another order on
another CPU, and the last bits of a result differ. The reproducibility page, "What reproduces
bitwise, and where", sets out what follows from that; this module is where it is decided, and every
comparison with a committed number goes through it:

- :func:`kernel_info`: what decides the kernels here, as every record states it in ``machine["kernels"]``;
- :func:`kernel_difference`: what differs between the kernels of a record and these (``""``: nothing);
- :func:`compare_evaluation`: a stored policy evaluated again against its record: bitwise where the
  kernels are the same, within :data:`~mcs.core.kernels.REEVALUATION_RTOL` where they differ or the record
  does not say;
- :func:`compare_retraining`: a job trained again against its record: bitwise where the kernels are
  the same, within the seed-to-seed spread where they differ (a training run carries the first bit that
  differs through every later update, so no tolerance on the digits would be honest).
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass

import numpy as np
import torch
from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
from scipy import stats

from mcs.core.machine import FORCED_ENVIRONMENTS, cpu_flags, forced_kernels

#: The largest relative difference accepted between a re-evaluation on other kernels and its record. A
#: policy's float32 forward pass rounds at about 6e-8 relative per operation, and an evaluation carries
#: that through its 20 slots of the float64 environment: the 375 committed evaluations with a stored
#: policy moved by at most 5.1e-8 on this project's AVX2 and baseline kernels, no count among them
#: (book/results/kernel_drift.json). 1e-6 leaves a margin of 20 over that and is still a hundred times
#: below the smallest difference the book reads (0.1 Mbit of about 1000 Mbit per episode).
REEVALUATION_RTOL = 1e-6
#: The version of this package's own arithmetic, the order in which the trainer's networks take their
#: sums (a convolution as a matrix product, the critics' copies of one quantity summed first, ...). The
#: trainer's speed work changed it from 1 to 2 with the same computation in exact arithmetic, so a
#: record made at an earlier commit reproduces within the tolerance or the seed spread here, not
#: bitwise (book: Reproducing the book, "Which commit made them"). Records name it in
#: ``machine["kernels"]["arithmetic"]``; one without it was made by version 1.
ARITHMETIC = 2
#: What :func:`kernel_difference` says of a record made before records named their kernels.
UNKNOWN = "the record does not name its kernels (it was made before records did)"
_PHRASES = {  # key of machine (or of machine["kernels"]) -> what differs, as rerun says it
    "torch_cpu_capability": "another CPU capability",
    "numpy_dispatch": "other NumPy loops",
    "cpu_flags": "other CPU flags",
    "mkl": "another MKL",
    "onednn": "another oneDNN",
    "threads": "another number of threads",
    "forced": "other forced kernels",
    "torch": "another PyTorch",
    "arithmetic": "another version of mcs's arithmetic",
    "numpy": "another NumPy",
}


@functools.cache  # the build of torch does not change while the process runs
def _library_versions() -> dict[str, str | None]:
    """The MKL and oneDNN versions torch was built with, from its build configuration."""
    config = torch.__config__.show()
    found = {
        "mkl": re.search(r"Math Kernel Library Version (\d[\w.]*)", config),
        "onednn": re.search(r"MKL-DNN v(\d[\w.]*)", config),
    }
    return {name: match.group(1) if match else None for name, match in found.items()}


def numpy_dispatch() -> list[str]:
    """The feature groups whose loops NumPy dispatches to here (``[]``: its baseline loops only)."""
    return [group for group in __cpu_dispatch__ if __cpu_features__.get(group)]


def kernel_info() -> dict:
    """What decides the kernels of this process: PyTorch's CPU capability, NumPy's dispatched loops, the
    CPU flags that matter (:data:`mcs.core.machine.KERNEL_CPU_FLAGS`), the MKL and oneDNN versions inside
    torch, torch's thread count, the forcing variables set (:data:`mcs.core.machine.FORCING_VARIABLES`) and
    the version of the package's own arithmetic (:data:`ARITHMETIC`)."""
    return {
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "numpy_dispatch": numpy_dispatch(),
        "cpu_flags": cpu_flags(),
        **_library_versions(),
        "threads": torch.get_num_threads(),
        "forced": forced_kernels(),
        "arithmetic": ARITHMETIC,
    }


def _shown(value) -> str:
    if isinstance(value, list):
        return "+".join(value) or "none"
    if isinstance(value, dict):
        return ", ".join(f"{k}={v}" for k, v in value.items()) or "none"
    return str(value)


def kernel_difference(recorded: dict, here: dict) -> str:
    """What differs between the kernels of the machine ``recorded`` (a record's ``machine``) and
    ``here`` (:func:`mcs.experiments.machine_info <mcs.experiments.provenance.machine_info>`), as one phrase
    per difference (``"another CPU capability (AVX2 here, AVX512 in the record)"``), joined by ``"; "``;
    ``""`` when nothing does. A record made before records named their kernels reads as
    :data:`~mcs.core.kernels.UNKNOWN`."""
    if "kernels" not in recorded:
        return UNKNOWN
    pairs = [(key, recorded.get(key), here.get(key)) for key in ("torch", "numpy")]
    earlier = {"arithmetic": 1}  # what a record made before a key existed had
    pairs += [
        (key, recorded["kernels"].get(key, earlier.get(key)), here["kernels"].get(key))
        for key in here["kernels"]
    ]
    return "; ".join(
        f"{_PHRASES[key]} ({_shown(now)} here, {_shown(then)} in the record)"
        for key, then, now in pairs
        if then != now
    )


def relative_difference(a, b) -> float:
    """The largest relative difference between two JSON-like values; ``inf`` where their shapes differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return math.inf
        return max((relative_difference(a[k], b[k]) for k in a), default=0.0)
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return math.inf
        return max((relative_difference(x, y) for x, y in zip(a, b, strict=True)), default=0.0)
    if isinstance(a, float) or isinstance(b, float):
        if not isinstance(a, int | float) or not isinstance(b, int | float):
            return math.inf
        if a == b or (math.isnan(a) and math.isnan(b)):
            return 0.0
        return abs(a - b) / max(abs(a), abs(b))
    return 0.0 if a == b else math.inf


@dataclass(frozen=True)
class Comparison:
    """What a comparison with a committed number found: its ``kind`` (``"bitwise"``, ``"tolerance"``
    or ``"seed spread"``), whether the numbers ``agree`` under it, and the ``statement`` that says so."""

    kind: str
    agrees: bool
    statement: str


def _bitwise(identical: bool, difference: str) -> Comparison | None:
    """The bitwise verdict where it decides: the numbers are identical (on any kernels), or the kernels are
    the same (:func:`kernel_difference` is empty), so nothing less than identical will do; else None."""
    if identical:
        return Comparison(
            "bitwise", True, "bitwise identical" + (f", though {difference}" if difference else "")
        )
    if not difference:
        return Comparison("bitwise", False, "NOT bitwise identical, though the kernels are the same")
    return None


def compare_evaluation(again: dict, recorded: dict, recorded_machine: dict, here: dict) -> Comparison:
    """An evaluation made ``here`` again (``again``) against the ``recorded`` one of a record made on
    ``recorded_machine``: bitwise where the kernels are the same, within
    :data:`~mcs.core.kernels.REEVALUATION_RTOL` (every number; counts and keys exactly) where they differ or
    the record does not name them."""
    difference = kernel_difference(recorded_machine, here)
    if (bitwise := _bitwise(again == recorded, difference)) is not None:
        return bitwise
    worst = relative_difference(again, recorded)
    agrees = worst <= REEVALUATION_RTOL
    return Comparison(
        "tolerance",
        agrees,
        f"{'within' if agrees else 'NOT within'} {REEVALUATION_RTOL:g} of the "
        f"record (largest relative difference {worst:.1e}): {difference}",
    )


def prediction_interval(seed_means: list[float], level: float = 0.95) -> tuple[float, float]:
    """The ``level`` prediction interval of one more seed's mean from ``seed_means`` (at least two):
    ``mean +- t_{n-1} * s * sqrt(1 + 1/n)``, with ``s`` the sample standard deviation over seeds."""
    if len(seed_means) < 2:
        raise ValueError(f"seed_means must hold at least two seeds' means, got {seed_means!r}")
    values = np.asarray(seed_means, dtype=float)
    n = len(values)
    half = stats.t.ppf(0.5 + level / 2, n - 1) * values.std(ddof=1) * math.sqrt(1 + 1 / n)
    return float(values.mean() - half), float(values.mean() + half)


def compare_retraining(
    again: dict, record: dict, identical_curves: bool, seed_means: list[float], here: dict
) -> Comparison:
    """A job trained and evaluated again ``here`` (``again``, its evaluation) against its ``record``:
    bitwise where the kernels are the same; where they differ, its processed Mbit within the 95%
    prediction interval of a new seed from ``seed_means``, the means of every seed of the record's job
    (:func:`prediction_interval`), or with one seed only within the record's 95% interval over its
    test episodes."""
    difference = kernel_difference(record["machine"], here)
    if (bitwise := _bitwise(identical_curves and again == record["evaluation"], difference)) is not None:
        return bitwise
    mean = again["processed_mbit_mean"]
    if len(seed_means) >= 2:
        low, high = prediction_interval(seed_means)
        where = f"the 95% prediction interval of a new seed from the job's {len(seed_means)} seeds"
    else:
        centre, half = (
            record["evaluation"]["processed_mbit_mean"],
            record["evaluation"]["processed_mbit_ci95"],
        )
        low, high = centre - half, centre + half
        where = "the record's 95% interval over its test episodes (one seed: no spread over seeds)"
    agrees = low <= mean <= high
    return Comparison(
        "seed spread",
        agrees,
        f"{'within' if agrees else 'OUTSIDE'} the seed-to-seed spread: "
        f"{mean:.1f} Mbit, {where} [{low:.1f}, {high:.1f}]: {difference}",
    )


def describe(info: dict) -> list[str]:
    """:func:`kernel_info` as the lines ``python -m mcs kernels`` prints."""
    return [
        f"torch CPU capability  {info['torch_cpu_capability']}",
        f"NumPy loops           {_shown(info['numpy_dispatch'])} (beyond its baseline)",
        f"CPU flags             {_shown(info['cpu_flags'] or [])}",
        f"MKL / oneDNN          {info['mkl']} / {info['onednn']}",
        f"torch threads         {info['threads']}",
        f"forced                {_shown(info['forced'])}",
    ]


def level_changes_kernels(level: str) -> bool:
    """Whether forcing ``level`` (:data:`mcs.core.machine.FORCED_ENVIRONMENTS`) would run other torch or NumPy
    kernels than this process runs: not so for ``"avx2"`` on a CPU without AVX-512."""
    if level not in FORCED_ENVIRONMENTS:
        raise ValueError(f"level must be one of {sorted(FORCED_ENVIRONMENTS)}, got {level!r}")
    info = kernel_info()
    disabled = set(FORCED_ENVIRONMENTS[level]["NPY_DISABLE_CPU_FEATURES"].split(","))
    return info["torch_cpu_capability"] != level.upper() or bool(disabled & set(info["numpy_dispatch"]))
