"""Protocol-aligned output grids: the same number of points in every protocol segment.

A campaign stores each curve at points placed segment by segment: every breakpoint of
the protocol is a point, moving segments get equally spaced points and holds get points
graded geometrically from their start (relaxation is fast at first and slow later). The
point count of each segment is fixed by a reference specimen, so point ``j`` means the
same phase of the test for every sample even though the segment durations scale with D
at a fixed approach rate. Curves of different samples therefore line up point by point:
a peak is always at the same index, which is what POD of curves and a surrogate need.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.optimize import brentq


@dataclasses.dataclass(frozen=True)
class GridRule:
    rate: float = 1.0          # points per second on moving segments (at the reference specimen)
    min_points: int = 16       # at least this many intervals per moving segment
    hold_points: int = 60      # intervals per hold
    hold_first: float = 0.05   # s, first interval of a hold
    #: s, first interval of a moving segment (0: equal intervals); the intervals then grow
    #: by ``growth`` until they reach the equal length that fills the rest of the segment,
    #: as the adaptive step control restarts after a start or reversal
    move_first: float = 0.0
    growth: float = 1.5
    #: s, last interval of a moving segment (0: not graded there); the intervals grow by
    #: ``last_growth`` away from the end. A relaxation's time error sits in the last two
    #: seconds of its ramp and the first seconds of its hold; no committed setting uses it
    #: (docs/studies/2026-12-25-step-grid-ends.md)
    move_last: float = 0.0
    #: the growth of the intervals away from the end (0: ``growth``)
    last_growth: float = 0.0
    #: 1/s: a moving segment whose |d delta / dt| (of the reference protocol) is below this
    #: is slow and takes ``slow_points`` intervals instead of ``min_points`` (0: no segment
    #: is slow). The FOM's time error per step falls with the loading rate: the paper's
    #: cyclic legs (0.0014 /s) keep 1 % of the peak force on half the intervals its fast
    #: ramps (0.037 /s) need (benchmarks/studies/ramp_cap_by_rate/)
    slow_rate: float = 0.0
    slow_points: int = 0


def _geometric(n: int, T: float, h0: float) -> np.ndarray:
    """n intervals over [0, 1] whose first is h0/T and which grow geometrically."""
    a = h0 / T
    if n * a >= 1.0:
        return np.linspace(0.0, 1.0, n + 1)
    # sum_{i<n} a r^i = 1  ->  a (r^n - 1) / (r - 1) = 1, r > 1
    lo, hi = 1.0 + 1e-12, 2.0
    while a * (hi ** n - 1.0) / (hi - 1.0) < 1.0:
        hi *= 2.0
    f = lambda r: a * math.expm1(n * math.log(r)) / (r - 1.0) - 1.0   # noqa: E731
    r = brentq(f, lo, hi, xtol=1e-15)
    h = a * r ** np.arange(n)
    u = np.concatenate([[0.0], np.cumsum(h)])
    return u / u[-1]


def _graded(n: int, T: float, h0: float, g: float) -> np.ndarray:
    """n intervals over [0, 1]: h0/T growing by g up to the cap H at which they fill it."""
    a = h0 / T
    if n * a >= 1.0:
        return np.linspace(0.0, 1.0, n + 1)
    steps = lambda H: np.minimum(a * g ** np.arange(n), H)      # noqa: E731
    H = brentq(lambda H: steps(H).sum() - 1.0, a, 1.0, xtol=1e-15)
    u = np.concatenate([[0.0], np.cumsum(steps(H))])
    return u / u[-1]


def _graded_both(n: int, T: float, h0: float, h1: float, g0: float, g1: float) -> np.ndarray:
    """n intervals over [0, 1]: h0/T at the start growing by g0 and h1/T at the end growing
    by g1 (backwards; 0: not graded there) up to the cap H at which they fill it."""
    i = np.arange(n)
    start = (h0 / T) * g0 ** i if h0 > 0 else np.full(n, np.inf)
    end = (h1 / T) * g1 ** (n - 1 - i) if h1 > 0 else np.full(n, np.inf)
    ramp = np.minimum(start, end)
    if ramp.sum() <= 1.0:               # growing too slowly to fill it even uncapped: equal intervals
        return np.linspace(0.0, 1.0, n + 1)
    H = brentq(lambda H: np.minimum(ramp, H).sum() - 1.0, 1e-300, 1.0, xtol=1e-15)
    u = np.concatenate([[0.0], np.cumsum(np.minimum(ramp, H))])
    return u / u[-1]


def unit_nodes(reference, rule: GridRule) -> list[np.ndarray]:
    """Point positions in [0, 1] for each segment of the reference protocol."""
    out = []
    for t0, t1, moving in reference.segments():
        T = t1 - t0
        if moving:
            slow = abs(reference(t1) - reference(t0)) / T < rule.slow_rate
            n = max(rule.slow_points if slow else rule.min_points, math.ceil(rule.rate * T - 1e-9))
            if rule.move_last > 0:
                out.append(_graded_both(n, T, rule.move_first, rule.move_last, rule.growth,
                                        rule.last_growth or rule.growth))
            else:
                out.append(_graded(n, T, rule.move_first, rule.growth) if rule.move_first > 0
                           else np.linspace(0.0, 1.0, n + 1))
        else:
            out.append(_geometric(rule.hold_points, T, rule.hold_first))
    return out


def times(protocol, nodes: list[np.ndarray]) -> np.ndarray:
    """Output times of ``protocol`` (same segment structure as the reference)."""
    segs = protocol.segments()
    if len(segs) != len(nodes):
        raise ValueError(f"protocol has {len(segs)} segments, the grid {len(nodes)}")
    parts = [np.zeros(1)]
    for (t0, t1, _), u in zip(segs, nodes):
        parts.append(t0 + (t1 - t0) * u[1:])
    t = np.concatenate(parts)
    t[-1] = protocol.duration
    return t


def refine(t, k: int) -> np.ndarray:
    """The times ``t`` (increasing) with every interval split into ``k`` equal ones."""
    t = np.asarray(t, float)
    if k == 1 or t.size < 2:
        return t.copy()
    inner = t[:-1, None] + np.diff(t)[:, None] * (np.arange(k) / k)[None, :]
    return np.concatenate([inner.ravel(), t[-1:]])


def breakpoint_index(nodes: list[np.ndarray]) -> np.ndarray:
    """Point index of every protocol breakpoint (0, end of segment 1, ...)."""
    return np.concatenate([[0], np.cumsum([len(u) - 1 for u in nodes])])


def sample_steps(t_out, t_step, values_step):
    """Curves at the output times from the converged steps (linear in time between steps).
    Points after the last converged step are NaN (a failed run keeps what converged)."""
    t_out = np.asarray(t_out, float)
    ok = t_out <= t_step[-1] + 1e-9 * max(1.0, abs(t_step[-1]))
    out = np.full(t_out.shape, np.nan)
    out[ok] = np.interp(t_out[ok], t_step, values_step)
    return out, int(ok.sum())
