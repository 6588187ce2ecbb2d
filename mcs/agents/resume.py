"""Resuming a training run: the one set of rules of ``python -m mcs train`` and of the experiment runner.

A checkpoint (:func:`save_checkpoint`) is
:meth:`TrainingRun.state_dict <mcs.agents.train.TrainingRun.state_dict>` (its format tag
:data:`mcs.agents.train.CHECKPOINT_FORMAT`, the run's description, the seconds trained and the trainer's
exact state) with the commit of the code that saved it (``None`` where the caller gives none) and the
caller's ``extra`` entries, written atomically (:func:`mcs.core.atomic.save_torch_atomic`). It holds named
tensors, ints, floats, strings and plain containers only, and is read with ``torch.load(weights_only=True)``:
nothing in it is unpickled as a Python object.

:func:`resume` reads one and decides:

- no file: the run starts from the beginning;
- a file that is not a usable checkpoint of this code: damaged (truncated, not a torch file), holding
  pickled Python objects, not a training checkpoint, written by an earlier version of mcs (format
  ``mcs-happo-checkpoint-v1``), saved by another commit (where the caller gives its commit), or with a
  training state that does not fit the run: it is moved aside to ``NAME.invalid`` with one line on
  stderr, ``PATH: PROBLEM; moved aside to NAME.invalid, and training starts from the beginning``
  (:func:`set_aside_line`), and the run starts from the beginning;
- a sound checkpoint of another run (a setting differs, see :func:`mcs.agents.train.run_differences`, or it
  trained more episodes than asked for): ``ValueError`` naming the file and the differences; the
  file is left as it is (it is someone's good work, and the command is probably the mistake);
- otherwise the run goes on from it.

:func:`train_with_checkpoints` is the loop both callers train in, and its docstring the rule of when
it saves.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import torch

from mcs.agents.train import CHECKPOINT_FORMAT, EARLIER_FORMATS, RunMismatch, TrainingRun
from mcs.core.atomic import save_torch_atomic
from mcs.core.validation import check, integer_at_least, number_rule, optional

# What to do about a sound checkpoint of another run (the only case :func:`resume` refuses).
WAY_ON = "rerun with --restart to start over (the old files are kept aside), or train into another folder"
INVALID_SUFFIX = ".invalid"


def save_checkpoint(
    path: Path | str, run: TrainingRun, commit: str | None = None, extra: dict | None = None
) -> None:
    """Write the checkpoint of ``run`` to ``path`` atomically, with ``commit`` and ``extra`` (a dict
    of tensors, numbers, strings and such dicts, that :func:`resume` returns)."""
    save_torch_atomic(path, {**run.state_dict(), "commit": commit, "extra": dict(extra or {})})


def set_aside_line(path: Path, problem: str, target: Path) -> str:
    """The line printed when a checkpoint is moved aside (the same for every caller)."""
    return f"{path}: {problem}; moved aside to {target.name}, and training starts from the beginning"


def _earlier_version(tag) -> str:
    return f"written by an earlier version of mcs (format {tag}), which this version cannot resume"


def _read(path: Path) -> tuple[dict | None, str | None]:
    """``(state, None)`` of a checkpoint of this format, or ``(None, problem)``."""
    try:
        with warnings.catch_warnings():  # torch warns of pickle protocols while it refuses a foreign file
            warnings.simplefilter("ignore")
            state = torch.load(path, weights_only=True, map_location="cpu")
    except pickle.UnpicklingError as exc:
        if "Unsupported global" in str(exc):  # a Python object to unpickle, which weights_only refuses
            return None, (
                "it holds pickled Python objects (as checkpoints of earlier versions of mcs "
                "could), which this version does not load"
            )
        return None, f"cannot be read as a checkpoint, it is damaged or not one ({_first_line(exc)})"
    except Exception as exc:  # truncated or foreign: torch raises RuntimeError, EOFError, IndexError, ...
        return None, f"cannot be read as a checkpoint, it is damaged or not one ({_first_line(exc)})"
    if not isinstance(state, dict):
        return None, f"not a training checkpoint (format {CHECKPOINT_FORMAT})"
    tag = state.get("format")
    inner = state.get("run")
    if tag is None and isinstance(inner, dict) and inner.get("format") in EARLIER_FORMATS:  # the runner's v1
        tag = inner["format"]
    if tag in EARLIER_FORMATS:
        return None, _earlier_version(tag)
    if tag != CHECKPOINT_FORMAT:
        return None, f"not a training checkpoint (format {CHECKPOINT_FORMAT})"
    return state, None


def _first_line(exc: BaseException) -> str:
    """The reason an exception gives, in one line (torch's own, after its advice, where it has one)."""
    text = str(exc)
    if "WeightsUnpickler error:" in text:
        text = text.split("WeightsUnpickler error:", 1)[1]
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[0] if lines else type(exc).__name__


def resume(run: TrainingRun, path: Path | str, commit: str | None = None) -> dict | None:
    """Go on with ``run`` from the checkpoint ``path`` where it is usable (rules: module docstring).

    Returns the ``extra`` entries saved with it, or ``None`` when the run starts from the beginning
    (no file, or a file moved aside to ``NAME.invalid``). With ``commit`` a checkpoint saved by other
    code is moved aside too. ``ValueError`` (file untouched) for a sound checkpoint of another run.
    """
    path = Path(path)
    if not path.is_file():
        return None
    state, problem = _read(path)
    if problem is None and commit is not None and state.get("commit") != commit:
        problem = f"saved by commit {str(state.get('commit'))[:10]}, not {commit[:10]}"
    if problem is None:
        try:
            run.load_state_dict(state)
        except RunMismatch as exc:
            raise ValueError(f"{path}: {exc}; {WAY_ON}") from exc
        except (ValueError, KeyError, TypeError, RuntimeError, AttributeError, IndexError) as exc:
            problem = f"its training state does not fit this run, it is damaged ({_first_line(exc)})"
        else:
            extra = state.get("extra")
            return dict(extra) if isinstance(extra, dict) else {}
    target = path.with_name(path.name + INVALID_SUFFIX)
    os.replace(path, target)
    print(set_aside_line(path, problem, target), file=sys.stderr, flush=True)
    return None


@contextlib.contextmanager
def _deferred_interrupt():
    """Within: a first Ctrl-C (SIGINT) is noted (the yielded function returns True from then on)
    instead of raised; a second raises ``KeyboardInterrupt`` at once. Outside the main thread, or
    where SIGINT is ignored or not Python's, nothing changes."""
    noted = []
    main = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGINT) if main else None
    if previous is None or previous is signal.SIG_IGN:
        yield lambda: False
        return

    def note(signum, frame):
        if noted:
            raise KeyboardInterrupt
        noted.append(signum)

    signal.signal(signal.SIGINT, note)
    try:
        yield lambda: bool(noted)
    finally:
        signal.signal(signal.SIGINT, previous)


def train_with_checkpoints(
    run: TrainingRun,
    path: Path | str | None = None,
    *,
    commit: str | None = None,
    every_iterations: int | None = None,
    every_s: float | None = None,
    extra: Callable[[], dict] | None = None,
    save_at_end: bool = False,
    after_step: Callable[[TrainingRun], None] | None = None,
    after_save: Callable[[TrainingRun], None] | None = None,
) -> None:
    """Train ``run`` to its end, saving its checkpoint to ``path`` (none without one) on a schedule.

    After an iteration that does not end the run, a checkpoint is saved when ``every_iterations``
    divides the number of iterations done, or when at least ``every_s`` seconds have passed since the
    last save (or since the call, before the first); with both, whichever comes first; with neither,
    no periodic saves. ``save_at_end`` saves once more when the run has ended. Ctrl-C (SIGINT, in the
    main thread) during an iteration lets that iteration finish, saves, and raises
    ``KeyboardInterrupt`` (a second Ctrl-C stops at once, without a save); any other exception,
    ``KeyboardInterrupt`` raised in another way included, propagates without a save, because the
    iteration it cut may be half done: the last checkpoint stands. Each save stores ``commit`` and
    ``extra()``; ``after_step(run)`` runs after each iteration, ``after_save(run)`` after each save.
    """
    check("every_iterations", every_iterations, optional(integer_at_least(1)))
    check("every_s", every_s, optional(number_rule(0.0)))

    def save() -> None:
        save_checkpoint(path, run, commit, extra() if extra is not None else None)
        if after_save is not None:
            after_save(run)

    last_save = time.monotonic()
    with _deferred_interrupt() if path is not None else contextlib.nullcontext(lambda: False) as interrupted:
        while not run.finished:
            run.step()
            if after_step is not None:
                after_step(run)
            if path is not None and interrupted():
                save()
                raise KeyboardInterrupt
            due = (every_iterations is not None and run.iteration % every_iterations == 0) or (
                every_s is not None and time.monotonic() - last_save >= every_s
            )
            if path is not None and due and not run.finished:
                save()
                last_save = time.monotonic()
    if path is not None and save_at_end:
        save()
