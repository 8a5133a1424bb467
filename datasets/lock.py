"""One writer per campaign folder: an exclusive lock file ``DIR/.lock``.

The lock is created atomically (``O_CREAT | O_EXCL``) and holds the writer's host, process
id, start time and spec hash. A second writer is refused with an error naming the
holder. A lock left by a process that no longer exists on this host (a run killed with
SIGKILL) is stale and taken over; a lock from another host is never taken over.
"""
from __future__ import annotations

import contextlib
import datetime
import json
import os
import socket
from pathlib import Path

from oomech.errors import InputError

NAME = ".lock"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:          # exists, owned by someone else
        return True
    return True


def _holder(path: Path) -> dict:
    try:
        h = json.loads(path.read_text())
        return h if isinstance(h, dict) else {}
    except (OSError, ValueError):
        return {}


def _stale(holder: dict) -> bool:
    pid = holder.get("pid")
    return holder.get("host") == socket.gethostname() and isinstance(pid, int) and not _alive(pid)


@contextlib.contextmanager
def held(folder, spec_hash: str = "", field: str = "out"):
    """Hold the folder's lock for the block; refuses (InputError naming ``field``) when
    another live writer holds it. The folder must exist."""
    path = Path(folder) / NAME
    me = {"host": socket.gethostname(), "pid": os.getpid(),
          "started": datetime.datetime.now().isoformat(timespec="seconds"), "spec_hash": spec_hash}
    for attempt in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            holder = _holder(path)
            if attempt == 0 and _stale(holder):
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
                continue
            who = (f"process {holder.get('pid')} on {holder.get('host')} since {holder.get('started')} "
                   f"(spec {holder.get('spec_hash') or '?'})") if holder else "an unreadable lock"
            raise InputError(field, f"{folder} is in use by another campaign run: {who}. Wait for it to end; "
                                    f"if that run is gone, remove {path}") from None
        with os.fdopen(fd, "w") as fh:
            json.dump(me, fh)
        break
    try:
        yield path
    finally:
        if _holder(path).get("pid") == me["pid"]:
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
