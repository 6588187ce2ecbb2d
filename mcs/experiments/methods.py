"""One registry of the experiments' methods, and one of the kinds of stored policy.

A :class:`Method` says in one place what a method is: its name, its label and plotting style, how a
job of it makes its policy (or, for an analysis, its record entries), which other jobs' policies it
reads, and what its record's streams are. A :class:`PolicyKind` says how a policy of one type is
stored beside its record and rebuilt from the record's ``policy`` entry. The experiments' own
methods register themselves in :mod:`mcs.experiments.happo_methods`,
:mod:`mcs.experiments.baseline_methods` and :mod:`mcs.experiments.derived_methods`; a new method is one
:func:`register_method` call in its own module, and the runner (:func:`mcs.experiments.run_job
<mcs.experiments.run.run_job>`), the records (:mod:`mcs.experiments.records`), the command line, the tables
and the figures read it from here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Trained:
    """What a method's ``train`` returns: the policy to score, its curves, the trainer's configuration,
    the episodes trained in earlier sittings (None when it started afresh) and what the record stores
    (``None``: the policy itself; or a ``policy`` entry already made, as a mixed policy's)."""

    policy: Any
    curves: dict = field(default_factory=dict)  # a dict of its own each (no shared default)
    trainer_config: dict | None = None
    resumed: int | None = None
    stored: Any = None


@dataclass(frozen=True)
class Method:
    """One method of the experiments.

    ``train(context)`` makes the policy of a job (:class:`mcs.experiments.run.JobContext` in,
    :class:`Trained` out); an analysis method has ``analyse(context)`` instead, which returns the record
    entries it writes in place of an evaluation (``record_key`` names the one it must hold).
    ``sources(job)`` names the jobs whose stored policies a job reads (``{role: job}``), so that
    ``reproduce`` runs it after them. ``seeded``: the record depends on the job's training seed.
    ``overrides``: the job may carry trainer overrides (``Job.trainer``). ``fresh_per_split``: the policy
    is made anew before each split it plays (a random policy's draws start again). ``extra_seeds(job,
    spec)``: streams the record names beside its splits' (the heuristic's search episodes).
    ``spell_overrides(trainer)``: the overrides as the job names them, where one setting has several
    spellings (one training, one job name).
    ``order``: the place of the method in the default-scenario bar chart (lower first).
    """

    name: str
    label: str
    style: dict = field(default_factory=dict)  # matplotlib keywords: color, marker, ls
    short_label: str | None = None  # under the bars, where the label is long
    train: Callable | None = None
    analyse: Callable | None = None
    record_key: str | None = None
    sources: Callable | None = None
    seeded: bool = False
    overrides: bool = False
    fresh_per_split: bool = False
    extra_seeds: Callable | None = None
    spell_overrides: Callable | None = None
    order: float = float("inf")

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or "__" in self.name or "/" in self.name:
            raise ValueError(f"Method.name must be a non-empty name without '__' or '/', got {self.name!r}")
        if (self.train is None) == (self.analyse is None):
            raise ValueError(f"method {self.name!r}: give exactly one of train and analyse")
        if (self.analyse is None) != (self.record_key is None):
            raise ValueError(f"method {self.name!r}: an analysis method names its record_key, no other does")

    @property
    def is_analysis(self) -> bool:
        return self.analyse is not None

    def source_jobs(self, job) -> dict:
        """The jobs whose stored policies ``job`` reads, ``{role: job}`` (empty for most methods)."""
        return {} if self.sources is None else self.sources(job)


@dataclass(frozen=True)
class PolicyKind:
    """How a stored policy of one type is written and read back.

    ``store(policy, out_dir, name)`` writes what the policy needs beside the record of job ``name``
    and returns the record's ``policy`` entry (without ``kind``); ``load(entry, cfg, out_dir,
    load_source)`` rebuilds the policy, ``load_source(job_name)`` giving the policy of another record in
    ``out_dir`` (a mixed policy's parts). ``suffix``: the file it writes, if any (``NAME + suffix``).
    """

    name: str
    policy_type: type | None  # the policies it stores (None: entries made by the method itself)
    store: Callable | None
    load: Callable
    suffix: str | None = None


#: The registry of methods, name -> :class:`Method` (:func:`register_method`).
METHODS: dict[str, Method] = {}
#: The registry of stored policies' kinds, name -> :class:`PolicyKind` (:func:`register_policy_kind`).
POLICY_KINDS: dict[str, PolicyKind] = {}


def register_method(method: Method) -> Method:
    """Add ``method`` to :data:`~mcs.experiments.methods.METHODS`; a name already taken raises
    ``ValueError``."""
    if method.name in METHODS:
        raise ValueError(f"a method named {method.name!r} is already registered")
    METHODS[method.name] = method
    return method


def register_policy_kind(kind: PolicyKind) -> PolicyKind:
    """Add ``kind`` to :data:`~mcs.experiments.methods.POLICY_KINDS`; a name already taken raises
    ``ValueError``."""
    if kind.name in POLICY_KINDS:
        raise ValueError(f"a policy kind named {kind.name!r} is already registered")
    POLICY_KINDS[kind.name] = kind
    return kind


def get_method(name: str) -> Method:
    """The registered method ``name``; ``ValueError`` naming the registered ones otherwise."""
    if name not in METHODS:
        raise ValueError(f"method must be one of {tuple(METHODS)}, got {name!r}")
    return METHODS[name]


def label(name: str) -> str:
    """The display name of a method, the name itself if it is not registered."""
    return METHODS[name].label if name in METHODS else name


def short_label(name: str) -> str:
    """The label under a bar: the short label where the method has one."""
    method = METHODS.get(name)
    return name if method is None else method.short_label or method.label


def style(name: str) -> dict:
    """The matplotlib keywords of a method's line, markers and bars."""
    return dict(get_method(name).style)


def bar_order() -> tuple[str, ...]:
    """The methods of the default-scenario bar chart, in their order (those with an ``order``)."""
    ranked = sorted((m for m in METHODS.values() if m.order != float("inf")), key=lambda m: m.order)
    return tuple(m.name for m in ranked)


def policy_kind_of(policy) -> PolicyKind:
    """The kind that stores ``policy``; ``ValueError`` naming its type if none does."""
    for kind in POLICY_KINDS.values():
        if kind.policy_type is not None and isinstance(policy, kind.policy_type):
            return kind
    raise ValueError(f"cannot store a policy of type {type(policy).__name__}")


def store_policy(policy, out_dir: Path | str, name: str) -> dict:
    """The record's ``policy`` entry of ``policy``, its files written into ``out_dir``."""
    if isinstance(policy, dict):  # an entry already made (a mixed policy names its source records)
        return policy
    kind = policy_kind_of(policy)
    return {"kind": kind.name, **kind.store(policy, Path(out_dir), name)}
