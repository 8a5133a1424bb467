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

A residual warp keeps a smooth part on the fixed grid and warps only the rest: the curve
is mean + c1 Phi1 + R(c Phi) at the warped positions, Phi1 the block's leading POD
modes and Phi all of them, so the warp moves the kinks that the smooth part leaves
instead of the curve's depth (benchmarks/residual_warp_screen.json: the cycles' ZP
curves, which a warp of the whole curve fits worse than the fixed grid). At zero logits
and zero c1 it is the plain POD expansion, so it can be added to a trained model.

The network that predicts a warped block's POD coefficients predicts its S K logits
too, and for a residual warp its smooth coefficients c1; :func:`layout` and
:func:`residual_layout` fix where they sit in its outputs. Two implementations of the same
arithmetic: numpy (prediction) and torch (training, differentiable); a test checks that
they agree.
"""
from __future__ import annotations

import functools
import threading

import numpy as np

from oomech import jit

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


def residual_layout(blocks, modes, selection, smooth_modes: int, knots: int, start: int) -> tuple:
    """((block index, slice of its smooth coefficients in the network's outputs), ...) for
    every block that ``selection`` names (:func:`selects`), in block order, from output
    column ``start``: a residual warp reads only what its block's leading ``smooth_modes``
    POD modes (``modes[b]`` at most), kept on the fixed grid, leave (none without warps)."""
    out, a = [], start
    if knots <= 0 or smooth_modes <= 0:
        return ()
    for b, (tag, q) in enumerate(blocks):
        if selects(selection, tag, q):
            m = min(int(smooth_modes), int(modes[b]))
            out.append((b, slice(a, a + m)))
            a += m
    return tuple(out)


def n_outputs(coefficients: int, *layouts) -> int:
    """The network's outputs: its ``coefficients`` POD coefficients, then the columns that
    the :func:`layout` and :func:`residual_layout` results ``layouts`` name."""
    return int(coefficients) + sum(sl.stop - sl.start for lay in layouts for _, sl in lay)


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
def _segments(grids: tuple, knots: int, dtype) -> tuple:
    """The positions of several grids side by side, one product per segment: ((its points'
    columns in the outputs, the (K + 1, points) block of its grid's :func:`_interpolation`
    matrix, its start), ...) for every segment of every grid in order (each point depends
    on its own segment's knot values only, so the blocks are all that is not zero of one
    product for all grids)."""
    out, c = [], 0
    for bp, P in grids:
        A, _ = _interpolation(bp, knots, P)
        S = len(bp) - 1
        for j in range(S):
            s, e = bp[j], bp[j + 1]
            w = e - s + int(j == S - 1)
            block = np.ascontiguousarray(A[j * (knots + 1):(j + 1) * (knots + 1), s:s + w], dtype=dtype)
            out.append((slice(c, c + w), block, s))
            c += w
    return tuple(out)


def _grids(grids) -> tuple:
    return tuple((tuple(int(b) for b in bp), int(P)) for bp, P in grids)


class Reader:
    """:func:`positions` and :func:`read_at` for up to ``rows`` rows at a time, each row
    the curves of one or more grids side by side (``grids``: ((breakpoints, points), ...),
    every segment in ``knots`` pieces), into work arrays made once: chunked prediction of
    many members, parameter sets and blocks with no temporaries, no float64 promotion and
    one pass per step, all in the curves' dtype.

    The caller decodes the curves into :meth:`curves`, where grid g has the P_g + 1
    columns :meth:`columns` names: the last repeats the end point, so that a position at
    the end reads it without a clamp. Calling the reader with (n, sum S_g K) logits (the
    grids' in order) returns the (n, sum P_g) warped values, grid g's in
    :meth:`outputs`, a view of a work array that the next call overwrites."""

    def __init__(self, rows: int, grids, knots: int, dtype=np.float32):
        self.grids = _grids(grids)
        self.rows, self.knots = int(rows), int(knots)
        self.dtype = np.dtype(dtype)
        for bp, P in self.grids:
            _check(bp, P)
        Ps = [P for _, P in self.grids]
        self.segments = sum(len(bp) - 1 for bp, _ in self.grids)
        self.width = sum(Ps) + len(Ps)                            # every grid's points and its pad
        n = self.rows
        if n * self.width >= (2 ** 24 if self.dtype == np.float32 else 2 ** 53):
            raise ValueError(f"{n} rows of {self.width} points: flat indices would not be exact in {self.dtype}")
        self._starts = np.cumsum([0] + [P + 1 for P in Ps])[:-1]  # each grid's first column in curves
        self._outs = np.cumsum([0] + Ps)[:-1]                     # and in the outputs
        self._R = np.empty((n, self.width), self.dtype)
        self._hi = np.empty((n, sum(Ps)), self.dtype)              # the warped values
        self._prepare()

    def _prepare(self):
        """The numpy read's work arrays and tables."""
        n, S, K, Ps = self.rows, self.segments, self.knots, [P for _, P in self.grids]
        self._segs = _segments(self.grids, K, self.dtype.type)
        m = sum(Ps)
        self._pos, self._fl, self._lo = (np.empty((n, m), self.dtype) for _ in range(3))
        self._idx = np.empty((n, m), np.intp)
        # the flat index of a point's position's first column: its row's, its grid's and
        # its segment's start (the products give positions within the segment)
        cols = np.concatenate([np.full(P, s) for s, P in zip(self._starts, Ps)])
        cols += np.concatenate([np.full(sl.stop - sl.start, a) for sl, _, a in self._segs])
        self._offs = (np.arange(n)[:, None] * self.width + cols).astype(self.dtype)
        # knot values per segment, the rows last: the softmax and its cumulative sum run
        # over K across all rows at once, and each segment's product reads its (K + 1, n)
        # block as the transposed operand
        self._w = np.empty((S, K, n), self.dtype)
        self._m = np.empty((S, 1, n), self.dtype)
        self._y = np.zeros((S, K + 1, n), self.dtype)
        self._y[:, K] = 1.0                                       # each segment's end, exactly

    def columns(self, g: int) -> slice:
        """Grid g's columns in :meth:`curves` (its points and the repeated end point)."""
        return slice(int(self._starts[g]), int(self._starts[g]) + self.grids[g][1] + 1)

    def outputs(self, g: int) -> slice:
        """Grid g's columns in the warped values."""
        return slice(int(self._outs[g]), int(self._outs[g]) + self.grids[g][1])

    def curves(self, n: int) -> np.ndarray:
        """(n, sum (P_g + 1)) array to decode the curves into (:meth:`columns`)."""
        return self._R[:n]

    def __call__(self, logits) -> np.ndarray:
        n = logits.shape[0]
        if n > self.rows:
            raise ValueError(f"at most {self.rows} rows at a time, got {n}")
        S, K = self.segments, self.knots
        w, mx, y = self._w[..., :n], self._m[..., :n], self._y[..., :n]
        np.copyto(w, np.asarray(logits).reshape(n, S, K).transpose(1, 2, 0), casting="same_kind")
        np.max(w, axis=1, keepdims=True, out=mx)                  # softmax over each segment's K
        w -= mx
        np.exp(w, out=w)
        w /= np.sum(w, axis=1, keepdims=True, out=mx)
        np.cumsum(w[:, :-1], axis=1, out=y[:, 1:-1])
        pos, fl, idx, lo, hi = self._pos[:n], self._fl[:n], self._idx[:n], self._lo[:n], self._hi[:n]
        for j, (cs, B, _) in enumerate(self._segs):               # positions within each segment
            np.matmul(y[j].T, B, out=pos[:, cs])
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


class CompiledReader(Reader):
    """A :class:`Reader` whose reads run in one compiled loop per row (numba,
    :func:`compiled`): the same positions and reads, the knot values in double precision,
    the positions and the interpolation in the curves' dtype."""

    def _prepare(self):
        """The compiled read's tables: per segment its first output column, its first
        column in :meth:`curves` and its length, per piece its output columns."""
        K = self.knots
        first, base, length, pieces = [], [], [], []
        for g, (bp, P) in enumerate(self.grids):
            for k in range(len(bp) - 1):
                s, e = bp[k], bp[k + 1]
                i0, _ = _segment_grid(s, e, k == len(bp) - 2, K)
                c0 = int(self._outs[g]) + s                 # the segment's first output column
                first.append(c0)
                base.append(float(self._starts[g] + s))
                length.append(float(e - s))
                # each piece's points: a contiguous run of the segment's (i0 rises)
                pieces.append(c0 + np.searchsorted(i0, np.arange(K + 1)))
        edges = np.array(pieces, np.intp)
        self._tables = (K, np.array(first, np.intp), np.array(base), np.array(length),
                        edges[:, :-1].ravel().copy(), edges[:, 1:].ravel().copy())

    def __call__(self, logits) -> np.ndarray:
        n = logits.shape[0]
        if n > self.rows:
            raise ValueError(f"at most {self.rows} rows at a time, got {n}")
        out = self._hi[:n]
        _kernels().read(np.ascontiguousarray(logits, self.dtype), self._R[:n], out, *self._tables)
        return out

    def member_stats(self, logits, lcols, r0, k, smooth, scol, post, colmap, f2, member, spread, curves, std):
        """The members' curves of the k rows from r0 (decoded into :meth:`curves`, member
        b's row r at b k + r) read and reduced into ``curves`` and ``std`` in one compiled
        pass per row (:func:`oomech.surrogate._warp_jit.member_stats`, whose arguments
        these are; ``std`` None: no spread)."""
        M = logits.shape[0]
        _kernels().member_stats(logits, lcols, self._R[:M * k], int(r0), smooth, scol, post, colmap, f2, int(member),
                               bool(spread and std is not None), curves, curves if std is None else std,
                               *self._tables)


def compiled():
    """The compiled loops (the module :mod:`oomech.surrogate._warp_jit`), or None: numba
    not importable, or ``OOMECH_NO_JIT=1`` (:func:`oomech.jit.switched_off`)."""
    return None if jit.switched_off() else _kernels()


@functools.lru_cache(maxsize=None)
def _kernels():
    try:
        from oomech.surrogate import _warp_jit
    except ImportError:                                    # pragma: no cover - numba is in the fast extra
        return None
    return _warp_jit


def reader(rows: int, grids, knots: int, dtype=np.float32) -> Reader:
    """A :class:`CompiledReader` where :func:`compiled` is available, else a
    :class:`Reader`; small ones (up to :data:`CACHED_READER_POINTS` points) are made once
    per thread and reused, the sixteen most recent kept."""
    rows, knots, grids = int(rows), int(knots), _grids(grids)
    kind = CompiledReader if compiled() is not None else Reader
    if rows * sum(P + 1 for _, P in grids) > CACHED_READER_POINTS:
        return kind(rows, grids, knots, dtype)
    key = (kind, rows, grids, knots, np.dtype(dtype).str)
    cache = _local.__dict__.setdefault("readers", {})
    r = cache.pop(key, None)
    if r is None:
        r = kind(rows, grids, knots, dtype)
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
