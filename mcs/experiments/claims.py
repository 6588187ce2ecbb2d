"""One runner per job: a claim file beside the result record (book: Reproducing the book, 'When
something goes wrong').

Before a runner of ``python -m mcs reproduce`` trains a job it creates ``NAME.claim`` in the result
folder, holding its host, process id and start time: written in full to a file of its own, then
hard-linked to the claim's name, which fails where the name exists (atomic on a local file system and on
NFS, so also in a cluster's home directory; a claim is never seen half-written). Another runner that
finds the claim skips the job, unless the claim is stale: its process is gone (on the same host) or it is
older than :data:`~mcs.experiments.claims.CLAIM_TIMEOUT_S` (any host); a stale claim is taken over. The
claim is removed when the job's record is written, or when its run fails. A stale claim is taken over by
renaming it aside (atomic, so of several runners that find it stale at the same instant exactly one
succeeds) and then claiming the job like a free one; a runner that finds it has renamed a fresh claim
instead (created in the instant between) puts it back.
"""

from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path

CLAIM_SUFFIX = ".claim"
CLAIM_TIMEOUT_S = 12 * 3600  #: far longer than any job of the paper budget (minutes)
WRITING_GRACE_S = 60.0  # a claim that cannot be read yet is being written, unless it is older than this


def claim_path(out_dir: Path | str, name: str) -> Path:
    return Path(out_dir) / f"{name}{CLAIM_SUFFIX}"


def _alive(pid: int) -> bool:
    """Whether process ``pid`` of this host runs (a zombie, killed but not yet reaped, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: it exists
        pass
    try:  # Linux: the state field of /proc/PID/stat, after the parenthesised command name
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True
    return state not in ("Z", "X")


def holder(path: Path) -> dict | None:
    """The claim's ``{"host", "pid", "since"}``, or None when it cannot be read."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and {"host", "pid", "since"} <= set(data) else None


def is_stale(path: Path, now: float | None = None) -> bool:
    """Whether the claim at ``path`` may be taken over (see the module docstring)."""
    now = time.time() if now is None else now
    data = holder(path)
    if data is None:
        try:
            return now - path.stat().st_mtime > WRITING_GRACE_S
        except FileNotFoundError:
            return True
    if now - float(data["since"]) > CLAIM_TIMEOUT_S:
        return True
    return data["host"] == socket.gethostname() and not _alive(int(data["pid"]))


def claim(out_dir: Path | str, name: str) -> bool:
    """Claim the job ``name`` in ``out_dir`` for this process; False when a live runner holds it.

    The claim is written in full to a file of this process's own first, then hard-linked to the claim's
    name (``link`` fails where the name exists, as ``O_EXCL`` does, on NFS too): a claim is never seen
    half-written, so a runner killed while claiming leaves either no claim or a whole one, whose dead
    process the next runner recognises."""
    path = claim_path(out_dir, name)
    path.parent.mkdir(parents=True, exist_ok=True)
    # a hidden temporary, as mcs.core.atomic writes them (one a killed runner leaves is never read)
    own = path.with_name(f".{path.name}.{socket.gethostname()}.{os.getpid()}.tmp")
    try:
        own.write_text(json.dumps({"host": socket.gethostname(), "pid": os.getpid(), "since": time.time()}))
    except OSError as exc:  # a read-only or full folder: leave nothing behind
        own.unlink(missing_ok=True)
        raise _cannot_claim(name, path, exc) from exc
    try:
        for _ in range(2):  # a stale claim is removed once, then claimed like a free one
            try:
                os.link(own, path)
            except FileExistsError:
                if not _take_over(path):
                    return False
                continue
            except OSError as exc:
                raise _cannot_claim(name, path, exc) from exc
            return True
        return False
    finally:
        own.unlink(missing_ok=True)


def _take_over(path: Path) -> bool:
    """Remove the claim at ``path`` if it is stale and no other runner removed it first."""
    if not is_stale(path):
        return False
    aside = path.with_name(f"{path.name}.{socket.gethostname()}.{os.getpid()}.{time.monotonic_ns()}")
    try:
        os.rename(path, aside)  # atomic: of several runners taking over, one renames the stale claim
    except FileNotFoundError:
        return False  # another runner took it over first
    if not is_stale(aside):  # a fresh claim made in the instant since is_stale(path): give it back
        try:
            os.link(aside, path)
        except FileExistsError:
            pass  # yet another claim is there now; its holder and the fresh claim's may both run the job
        aside.unlink(missing_ok=True)
        return False
    aside.unlink(missing_ok=True)
    return True


def _cannot_claim(name: str, path: Path, exc: OSError) -> OSError:
    return OSError(
        exc.errno,
        f"cannot claim the job {name} in the folder {path.parent} ({exc.strerror}); "
        "nothing was written there",
    )


def release(out_dir: Path | str, name: str) -> None:
    """Remove this process's claim of ``name`` (a claim taken over by another runner stays)."""
    path = claim_path(out_dir, name)
    data = holder(path)
    if data is not None and data["host"] == socket.gethostname() and int(data["pid"]) == os.getpid():
        path.unlink(missing_ok=True)
