"""Where a measured number comes from: the commit, machine, date and command of a run.

Every benchmark and study writes its JSON through :func:`write`, which adds one
``provenance`` record (:func:`stamp`) beside the results, so any number in the docs can be
traced to the code and machine that produced it and rerun with the same command.
"""
from __future__ import annotations

import datetime
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path

from oomech import __version__, io

ROOT = Path(__file__).resolve().parents[1]


def _git(*args) -> str | None:
    try:
        r = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() if r.returncode == 0 else None


def command(argv=None) -> str:
    """The command line that ran this process, as a user would retype it."""
    argv = list(sys.argv if argv is None else argv)
    if argv and argv[0].endswith(".py"):
        p = Path(argv[0]).resolve()
        argv[0] = str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(p)
        argv = ["python", *argv]
    return shlex.join(argv)


def stamp(argv=None) -> dict:
    """``commit`` (None outside a git checkout), ``dirty`` (uncommitted changes to tracked
    files), ``machine``, ``cpus``, ``python``, ``oomech`` version, ``date`` (UTC, ISO 8601)
    and ``command``."""
    commit = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain", "--untracked-files=no") if commit else None
    return {"commit": commit, "dirty": bool(status) if status is not None else None,
            "machine": f"{platform.node()} ({platform.machine()}, {platform.system()} {platform.release()})",
            "cpus": os.cpu_count(), "python": platform.python_version(), "oomech": __version__,
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "command": command(argv)}


def write(result: dict, path, argv=None) -> Path:
    """Write a benchmark's ``result`` as JSON at ``path`` with its :func:`stamp` under
    ``provenance`` (an existing ``provenance`` key in ``result`` is replaced)."""
    out = {**dict(result), "provenance": stamp(argv)}
    io.write_json(out, path)
    return Path(path)
