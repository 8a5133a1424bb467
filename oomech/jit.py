"""The switch that the compiled (numba) loops share: ``OOMECH_NO_JIT=1`` makes every
one of them take its numpy reference instead (for checks and timings against it)."""
from __future__ import annotations

import os


def switched_off() -> bool:
    """Whether ``OOMECH_NO_JIT`` asks for the numpy paths (any value but empty or 0)."""
    return os.environ.get("OOMECH_NO_JIT", "") not in ("", "0")
