"""The switch that the compiled (numba) loops share: ``OOMECH_NO_JIT=1`` makes every
one of them take its numpy reference instead (for checks and timings against it)."""
from __future__ import annotations

import functools
import importlib
import os


def switched_off() -> bool:
    """Whether ``OOMECH_NO_JIT`` asks for the numpy paths (any value but empty or 0)."""
    return os.environ.get("OOMECH_NO_JIT", "") not in ("", "0")


def module(name: str):
    """The compiled module ``name`` (imported once; numba compiles or loads its cache then),
    or None when switched off or when it cannot be imported (numba missing)."""
    return None if switched_off() else _imported(name)


@functools.lru_cache(maxsize=None)
def _imported(name: str):
    try:
        return importlib.import_module(name)
    except ImportError:                                    # pragma: no cover
        return None
