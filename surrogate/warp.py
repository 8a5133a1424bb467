"""Learned time warps of output curves: a kink whose time moves with the parameters can
move instead of being smoothed.

A curve on a protocol's grid of P points with breakpoints b_0 = 0 < b_1 < ... < b_S = P-1
(point indices) is read from a reference curve R at warped positions: within each
segment [b_j, b_{j+1}] the warp is monotone and piecewise linear in K equal pieces, its
knot values the cumulative sums of a softmax of K logits, so it maps the segment onto
itself, keeps every breakpoint in place and is the identity at zero logits. The
reference curve is read by linear interpolation between its points. Positions are in
point-index units throughout (the grid's own spacing, which is already finer where the
protocol changes fastest).

The network that predicts a warped block's POD coefficients predicts its S K logits
too; :func:`layout` fixes where they sit in its outputs. Two implementations of the same
arithmetic: numpy (prediction) and torch (training, differentiable); a test checks that
they agree.
"""
from __future__ import annotations

import functools
import threading

import numpy as np

#: readers of at most this many curve points are kept for reuse, per thread (small
#: batches: their set-up would otherwise cost as much as their reads)
CACHED_READER_POINTS = 1 << 16
_local = threading.local()


def n_logits(breakpoints, knots: int) -> int:
    return (len(breakpoints) - 1) * int(knots)


def selects(selection, tag: str, quantity: str) -> bool:
    """Whether a block is warped: ``selection`` names quantities (every protocol's block
    of it) or ``tag/quantity`` blocks."""
    return quantity in selection or f"{tag}/{quantity}" in selection


def layout(blocks, breakpoints: dict, selection, knots: int, start: int) -> tuple:
    """((block index, slice of the logits in the network's outputs), ...) for every block
    that ``selection`` names (:func:`selects`), in block order, from output column ``start``."""
    out, a = [], start
    if knots <= 0:
        return ()
    for b, (tag, q) in enumerate(blocks):
        if selects(selection, tag, q):
            m = n_logits(breakpoints[tag], knots)
            out.append((b, slice(a, a + m)))
            a += m
    return tuple(out)


def _check(breakpoints, points: int):
    bp = np.asarray(breakpoints, int)
    if bp.ndim != 1 or bp.size < 2 or bp[0] != 0 or bp[-1] != points - 1 or np.any(np.diff(bp) <= 0):
        raise ValueError(f"breakpoints must rise from 0 to {points - 1}, got {bp.tolist()}")
    return bp


def _segment_grid(a: int, b: int, last: bool, knots: int):
    """Piece index and fraction within it of the points of [a, b) (with b if last)."""
    tau = (np.arange(a, b + int(last), dtype=float) - a) / (b - a) * knots
    i0 = np.minimum(np.floor(tau).astype(int), knots - 1)
    return i0, tau - i0


@functools.lru_cache(maxsize=64)
def _interpolation(breakpoints: tuple, knots: int, points: int):
    """(S (K+1), points) matrix A and (points,) offsets a such that the positions are
    ``a + y A``, y the (S (K+1),) knot values of every segment side by side (each point
    is its segment's start plus its length times the linear interpolation between the two
    knot values around it; computed once per grid)."""
    bp = _check(breakpoints, points)
    S = bp.size - 1
    A = np.zeros((S * (knots + 1), points))
    a = np.empty(points)
    for j in range(S):
        s, e = int(bp[j]), int(bp[j + 1])
        i0, f = _segment_grid(s, e, j == S - 1, knots)
        cols = np.arange(s, s + i0.size)
        A[j * (knots + 1) + i0, cols] = (e - s) * (1 - f)
        A[j * (knots + 1) + i0 + 1, cols] += (e - s) * f
        a[cols] = s
    return A, a


@functools.lru_cache(maxsize=64)
def _interpolation_as(breakpoints: tuple, knots: int, points: int, dtype) -> tuple:
    A, a = _interpolation(breakpoints, knots, points)
    return A.astype(dtype), a.astype(dtype)


def positions(logits, breakpoints, knots: int, points: int) -> np.ndarray:
    """(..., points) warped positions (index units) from (..., S K) logits (numpy)."""
    logits = np.asarray(logits)
    dt = logits.dtype
    A, a = _interpolation_as(tuple(int(b) for b in breakpoints), int(knots), int(points), dt.type)
    S = len(breakpoints) - 1
    L = logits.reshape(logits.shape[:-1] + (S, knots))
    w = np.exp(L - L.max(axis=-1, keepdims=True))
    w /= w.sum(axis=-1, keepdims=True)
    y = np.zeros(L.shape[:-1] + (knots + 1,), dt)
    np.cumsum(w[..., :-1], axis=-1, out=y[..., 1:-1])
    y[..., -1] = 1.0                                   # the segment's end, exactly
    pos = y.reshape(y.shape[:-2] + (-1,)) @ A
    pos += a
    return pos


def read_at(R, pos) -> np.ndarray:
    """(..., P) values of curves ``R`` (..., P) at positions ``pos`` (..., P) in [0, P-1],
    linear interpolation between points (numpy; the result has R's dtype)."""
    R = np.ascontiguousarray(R)
    P = R.shape[-1]
    i0 = pos.astype(np.intp)                 # positions are >= 0: truncation is the floor
    np.minimum(i0, P - 2, out=i0)
    f = (pos - i0).astype(R.dtype, copy=False)
    i0 += np.arange(0, R.size, P).reshape(R.shape[:-1] + (1,))
    flat = R.reshape(-1)
    lo = flat.take(i0)
    i0 += 1
    hi = flat.take(i0)
    hi -= lo
    hi *= f
    hi += lo
    return hi


@functools.lru_cache(maxsize=64)
def _knot_matrix(breakpoints: tuple, knots: int, points: int, dtype) -> np.ndarray:
    """:func:`_interpolation`'s matrix with its offsets as one more row (for knot values
    followed by a 1)."""
    A, a = _interpolation(breakpoints, knots, points)
    return np.vstack([A, a]).astype(dtype)


class Reader:
    """:func:`positions` and :func:`read_at` for up to ``rows`` curves at a time, into
    work arrays made once (chunked prediction of many members and parameter sets: no
    temporaries, no float64 promotion, few passes, all in the curves' dtype).

    The caller decodes the curves into :meth:`curves`, which has P + 1 columns: the last
    repeats the end point, so that a position at the end reads it without a clamp. Calling
    the reader with (n, S K) logits returns the (n, P) warped values, a view of a work
    array that the next call overwrites."""

    def __init__(self, rows: int, breakpoints, knots: int, points: int, dtype=np.float32):
        bp = tuple(int(b) for b in breakpoints)
        self.rows, self.points, self.knots, self.segments = int(rows), int(points), int(knots), len(bp) - 1
        self.dtype = np.dtype(dtype)
        n, P, S, K = self.rows, self.points, self.segments, self.knots
        if n * (P + 1) >= (2 ** 24 if self.dtype == np.float32 else 2 ** 53):
            raise ValueError(f"{n} rows of {P + 1} points: flat indices would not be exact in {self.dtype}")
        self._A = _knot_matrix(bp, K, P, self.dtype.type)
        self._R = np.empty((n, P + 1), self.dtype)
        self._pos, self._fl, self._hi = (np.empty((n, P), self.dtype) for _ in range(3))
        self._lo = np.empty((n, P), self.dtype)
        self._idx = np.empty((n, P), np.intp)
        self._offs = np.arange(0, n * (P + 1), P + 1).astype(self.dtype)[:, None]
        self._y = np.zeros((n, S * (K + 1) + 1), self.dtype)       # knot values, then a 1
        self._y[:, K::K + 1] = 1.0                                # each segment's end, exactly
        self._y[:, -1] = 1.0

    def curves(self, n: int) -> np.ndarray:
        """(n, P + 1) array to decode the curves into (their end point repeated last)."""
        return self._R[:n]

    def __call__(self, logits) -> np.ndarray:
        n = logits.shape[0]
        if n > self.rows:
            raise ValueError(f"at most {self.rows} rows at a time, got {n}")
        S, K = self.segments, self.knots
        L = np.asarray(logits, self.dtype).reshape(n, S, K)
        w = L - L.max(axis=-1, keepdims=True)
        np.exp(w, out=w)
        w /= w.sum(axis=-1, keepdims=True)
        y = self._y[:n]
        np.cumsum(w[..., :-1], axis=-1, out=y[:, :-1].reshape(n, S, K + 1)[..., 1:-1])
        pos, fl, idx, lo, hi = self._pos[:n], self._fl[:n], self._idx[:n], self._lo[:n], self._hi[:n]
        np.matmul(y, self._A, out=pos)
        np.floor(pos, out=fl)
        pos -= fl                                                 # the fraction in its interval
        fl += self._offs[:n]
        np.copyto(idx, fl, casting="unsafe")                      # flat index of the point below
        flat = self._R[:n].reshape(-1)
        flat.take(idx, out=lo, mode="clip")                       # in range by construction; clip skips buffering
        flat[1:].take(idx, out=hi, mode="clip")                   # the point above
        hi -= lo
        hi *= pos
        hi += lo
        return hi


def reader(rows: int, breakpoints, knots: int, points: int, dtype=np.float32) -> Reader:
    """A :class:`Reader`; small ones (up to :data:`CACHED_READER_POINTS` points) are made
    once per thread and reused, the sixteen most recent kept."""
    rows, points, knots = int(rows), int(points), int(knots)
    if rows * (points + 1) > CACHED_READER_POINTS:
        return Reader(rows, breakpoints, knots, points, dtype)
    key = (rows, tuple(int(b) for b in breakpoints), knots, points, np.dtype(dtype).str)
    cache = _local.__dict__.setdefault("readers", {})
    r = cache.pop(key, None)
    if r is None:
        r = Reader(rows, breakpoints, knots, points, dtype)
    cache[key] = r                                     # most recent last
    while len(cache) > 16:
        cache.pop(next(iter(cache)))
    return r


def positions_torch(logits, breakpoints, knots: int, points: int):
    """:func:`positions` in torch (differentiable in the logits)."""
    import torch

    bp = _check(breakpoints, points)
    parts = []
    for j in range(bp.size - 1):
        a, b = int(bp[j]), int(bp[j + 1])
        w = torch.softmax(logits[..., j * knots:(j + 1) * knots], dim=-1)
        y = torch.cat([torch.zeros(w.shape[:-1] + (1,), dtype=w.dtype), torch.cumsum(w[..., :-1], -1),
                       torch.ones(w.shape[:-1] + (1,), dtype=w.dtype)], -1)
        i0, f = _segment_grid(a, b, j == bp.size - 2, knots)
        i0t = torch.as_tensor(i0)
        ft = torch.as_tensor(f, dtype=w.dtype)
        parts.append(a + (b - a) * (y[..., i0t] * (1 - ft) + y[..., i0t + 1] * ft))
    return torch.cat(parts, -1)


def read_at_torch(R, pos):
    """:func:`read_at` in torch (differentiable in ``R`` and ``pos``)."""
    import torch

    P = R.shape[-1]
    i0 = torch.clamp(pos.detach().floor().long(), 0, P - 2)
    f = pos - i0
    return torch.gather(R, -1, i0) * (1 - f) + torch.gather(R, -1, i0 + 1) * f
