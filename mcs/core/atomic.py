"""Atomic file writes: a reader (or a run killed mid-write) sees the old file or the whole new one.

Each writer fills a temporary file in the target's folder, flushes it to disk and renames it over
the target with ``os.replace`` (atomic on POSIX); on any error the temporary file is removed and
the old file is left as it was. The new file gets the permissions of any file the process creates
(``0o666`` less the umask), not the owner-only mode of ``tempfile.mkstemp``.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np


def _new_file_mode() -> int:
    umask = os.umask(0)  # the only portable way to read the umask is to set it
    os.umask(umask)
    return 0o666 & ~umask


def write_atomic(path: Path | str, write: Callable[[object], None], binary: bool = False) -> None:
    """Create ``path`` by calling ``write(handle)`` on a temporary file, then renaming it."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise _unwritable(path, exc) from exc
    try:
        with os.fdopen(fd, "wb" if binary else "w") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, _new_file_mode())
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise _unwritable(path, exc) from exc
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _unwritable(path: Path, exc: OSError) -> OSError:
    """The error of a write that failed: the folder, why (read-only, full, ...), and that nothing changed."""
    reason = exc.strerror or str(exc)
    return type(exc)(
        exc.errno,
        f"cannot write {path.name} into the folder {path.parent} ({reason}); "
        f"nothing was written there and every file already in it is unchanged",
    )


def write_json_atomic(path: Path | str, data) -> None:
    """``data`` as indented JSON (numpy arrays and scalars as plain lists and numbers)."""
    write_atomic(path, lambda handle: json.dump(data, handle, indent=1, default=_json_default))


def write_text_atomic(path: Path | str, text: str) -> None:
    write_atomic(path, lambda handle: handle.write(text))


def save_torch_atomic(path: Path | str, obj) -> None:
    """``torch.save(obj)`` to ``path``, atomically."""
    import torch  # deferred: the notebook runner loads this module by its path, without torch (seconds)

    write_atomic(path, lambda handle: torch.save(obj, handle), binary=True)


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot write {type(value).__name__} to JSON")
