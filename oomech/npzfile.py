"""Model files as plain arrays in a NumPy ``.npz`` with one JSON header (format coding only).

Reading uses ``numpy.load(allow_pickle=False)``: no code in a file is ever executed. A
missing, truncated or corrupted file, a file without a header and a file of another
format or version are refused with an :class:`~oomech.errors.InputError` naming ``field``.
"""
from __future__ import annotations

import json
import zipfile
import zlib
from pathlib import Path

import numpy as np

from oomech.errors import InputError
from oomech.io import atomic_path


def write(path, arrays: dict, header: dict) -> Path:
    path = Path(path)
    arrays = dict(arrays, header=np.array(json.dumps(header, sort_keys=True)))
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
    return path


def read(path, field: str, fmt: str, version: int, what: str):
    """(arrays, header) of a file of format ``fmt`` and ``version``."""
    path = Path(path)
    if not path.is_file():
        raise InputError(field, f"file not found: {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, zlib.error, OSError, ValueError, EOFError, KeyError, RuntimeError) as exc:
        raise InputError(field, f"{path} is not a readable {what} file (truncated or corrupted?): "
                                f"{type(exc).__name__}: {exc}") from None
    if "header" not in arrays:
        raise InputError(field, f"{path} has no header: not an oomech {what} file")
    try:
        h = json.loads(str(arrays.pop("header")))
    except json.JSONDecodeError as exc:
        raise InputError(field, f"{path}: header is not valid JSON ({exc})") from None
    if not isinstance(h, dict) or h.get("format") != fmt:
        raise InputError(field, f"{path} is a {h.get('format') if isinstance(h, dict) else None!r} file, not an {fmt!r} file")
    if h.get("format_version") != version:
        raise InputError(field, f"{path}: format version {h.get('format_version')!r}, this oomech reads {version}")
    return arrays, h


def require(arrays, names, path, field):
    missing = [k for k in names if k not in arrays]
    if missing:
        raise InputError(field, f"{path}: arrays missing: {', '.join(missing[:5])}")


def check_header(h: dict, schema: dict, path, field: str) -> None:
    """The header's keys against ``schema`` (key -> type or tuple of types; a key ending
    in ``?`` is optional): one InputError naming ``field`` that lists every problem."""
    problems = []
    for key, kind in schema.items():
        optional = key.endswith("?")
        key = key.rstrip("?")
        if key not in h:
            if not optional:
                problems.append(f"{key!r} missing")
            continue
        kinds = kind if isinstance(kind, tuple) else (kind,)
        v = h[key]
        if isinstance(v, bool) and bool not in kinds or not isinstance(v, kinds):
            problems.append(f"{key!r} must be {' or '.join(k.__name__ for k in kinds)}, got {type(v).__name__}")
    if problems:
        raise InputError(field, f"{path}: malformed header: " + "; ".join(problems))
