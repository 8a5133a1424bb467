"""Loading protocols: piecewise-linear global strain delta(t) = u(t)/D (MODEL.md §1).

u is the total approach (both plates, or sphere against support). A protocol is a
validated, immutable list of breakpoints; segments are either *moving* (delta changes)
or *holds*. Factories give the paper's relaxation and cyclic tests; any history can be
read from a two-column text file (time in s, delta).
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from oomech.errors import InputError


@dataclasses.dataclass(frozen=True)
class Protocol:
    name: str
    times: np.ndarray      # (n,) s, strictly increasing, times[0] = 0
    delta: np.ndarray      # (n,) in [0, 1)

    def __post_init__(self):
        t = np.asarray(self.times, dtype=float)
        d = np.asarray(self.delta, dtype=float)
        if t.ndim != 1 or t.shape != d.shape or t.size < 2:
            raise InputError("protocol", "needs at least two (time, delta) breakpoints of equal length")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(d))):
            raise InputError("protocol", "times and delta must be finite numbers")
        if t[0] != 0.0:
            raise InputError("protocol.time", f"must start at 0 s, got {t[0]:g}")
        if np.any(np.diff(t) <= 0.0):
            i = int(np.nonzero(np.diff(t) <= 0.0)[0][0])
            raise InputError("protocol.time", f"must be strictly increasing; t[{i + 1}] = {t[i + 1]:g} <= t[{i}] = {t[i]:g}")
        if np.any(d < 0.0) or np.any(d >= 1.0):
            bad = d[(d < 0.0) | (d >= 1.0)][0]
            raise InputError("protocol.delta", f"allowed range is [0, 1), got {bad:g}")
        if d[0] != 0.0:
            raise InputError("protocol.delta", f"must start at 0 (undeformed), got {d[0]:g}")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "delta", d)

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def __call__(self, t):
        return np.interp(t, self.times, self.delta)

    def segments(self):
        """(t0, t1, moving) for each segment."""
        return [(float(a), float(b), bool(da != db)) for a, b, da, db in
                zip(self.times[:-1], self.times[1:], self.delta[:-1], self.delta[1:])]

    def scaled(self, duration: float) -> "Protocol":
        """The same history compressed to a shorter duration (for fast tests)."""
        return Protocol(self.name, self.times * (duration / self.duration), self.delta)


def _check_rate(rate):
    if not (np.isfinite(rate) and rate > 0.0):
        raise InputError("rate", f"allowed range is (0, inf) um/s, got {rate!r}")


def relaxation(D: float, rate: float = 5.25, delta: float = 0.6, hold: float = 300.0) -> Protocol:
    """Ramp at ``rate`` (µm/s of approach) to ``delta``, then hold."""
    _check_rate(rate)
    if not (0.0 < delta < 1.0):
        raise InputError("delta", f"allowed range is (0, 1), got {delta!r}")
    if not (np.isfinite(hold) and hold >= 0.0):
        raise InputError("hold", f"allowed range is [0, inf) s, got {hold!r}")
    t_ramp = delta * D / rate
    times = [0.0, t_ramp] + ([t_ramp + hold] if hold > 0 else [])
    return Protocol("relaxation", np.array(times), np.array([0.0, delta] + ([delta] if hold > 0 else [])))


def cyclic(D: float, rate: float = 0.2, delta: float = 0.6, cycles: int = 1) -> Protocol:
    """Load to ``delta`` and unload at the same ``rate``, ``cycles`` times."""
    _check_rate(rate)
    if not (0.0 < delta < 1.0):
        raise InputError("delta", f"allowed range is (0, 1), got {delta!r}")
    if int(cycles) != cycles or cycles < 1:
        raise InputError("cycles", f"must be an integer >= 1, got {cycles!r}")
    leg = delta * D / rate
    times = np.arange(2 * int(cycles) + 1) * leg
    d = np.zeros(times.size)
    d[1::2] = delta
    return Protocol("cyclic", times, d)


def from_file(path) -> Protocol:
    """Two columns, time (s) and delta; '#' comments, commas or whitespace."""
    path = Path(path)
    if not path.is_file():
        raise InputError("protocol", f"file not found: {path}")
    try:
        data = np.loadtxt(path, delimiter=None if "," not in path.read_text() else ",", ndmin=2)
    except ValueError as exc:
        raise InputError("protocol", f"{path}: expected two numeric columns (time s, delta): {exc}") from None
    if data.shape[1] != 2:
        raise InputError("protocol", f"{path}: expected two columns (time s, delta), got {data.shape[1]}")
    return Protocol(path.stem, data[:, 0], data[:, 1])


def named(name: str, D: float) -> Protocol:
    if name == "relaxation":
        return relaxation(D)
    if name == "cyclic":
        return cyclic(D)
    return from_file(name)
