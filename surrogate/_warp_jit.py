"""numba-compiled warped read (the arithmetic of :class:`oomech.surrogate.warp.Reader`);
imported only by :func:`oomech.surrogate.warp.compiled`, so numba is imported at first
use. Within a piece of a segment the warp is linear in the point index, so each point
costs one multiply-add for its position and one linear interpolation for its value, in
one loop, in the curves' own precision (float32 values with float64 positions cost
1.1-1.3 times as much per point); compiled code is cached on disk next to this file."""
import numpy as np
from numba import njit

_jit = njit(cache=True, nogil=True)


@_jit
def knot_values(lr, a, K, y):
    """y_0 = 0 < ... < y_K = 1: the cumulative sums of the softmax of lr[a:a + K]."""
    mx = np.float64(lr[a])
    for i in range(1, K):
        mx = max(mx, np.float64(lr[a + i]))
    tot = 0.0
    for i in range(K):
        e = np.exp(np.float64(lr[a + i]) - mx)
        y[i + 1] = e
        tot += e
    y[0] = 0.0
    acc = 0.0
    for i in range(1, K):
        acc += y[i] / tot
        y[i] = acc
    y[K] = 1.0


@_jit
def read_row(lr, Rr, orow, knots, seg_first, seg_base, seg_length, piece_first, piece_stop, y):
    """One row of :func:`read` (``y``: (K + 1,) work array)."""
    ft = Rr.dtype.type
    K, S = knots, seg_length.shape[0]
    last = ft(Rr.shape[0] - 1)
    for j in range(S):
        knot_values(lr, j * K, K, y)
        L, x0 = seg_length[j], seg_first[j]
        for i in range(K):
            d = y[i + 1] - y[i]
            A, B = ft(seg_base[j] + L * (y[i] - i * d)), ft(K * d)
            ca, cb = piece_first[j * K + i], piece_stop[j * K + i]
            if cb > ca and not (A + B * ft(ca - x0) >= 0 and A + B * ft(cb - 1 - x0) < last):
                orow[ca:cb] = np.nan                 # linear in c: the ends bound the positions
                continue
            for c in range(ca, cb):
                p = A + B * ft(c - x0)
                i0 = np.uint32(p)                    # p >= 0: truncation is the floor
                t = p - ft(i0)
                lo = Rr[i0]
                orow[c] = lo + t * (Rr[i0 + np.uint32(1)] - lo)


@_jit
def read(logits, R, out, knots, seg_first, seg_base, seg_length, piece_first, piece_stop):
    """out[r, c] = R[r] read by linear interpolation at point c's warped position, in R's
    precision.

    Segment j's knot values y are :func:`knot_values` of its K = ``knots`` logits
    (columns j K ... j K + K - 1 of ``logits``). Its point x = c - seg_first[j] (output
    column c) lies in piece i (output columns piece_first[j K + i] ... piece_stop[j K + i]
    - 1) at tau = x K / L, L = seg_length[j], so its position in R's columns is
    seg_base[j] + L (y_i + (tau - i) d) = seg_base[j] + L (y_i - i d) + K d x,
    d = y_(i+1) - y_i (the base is its grid's first column plus the segment's start).
    Indices derived from positions are unsigned (no negative-index wraparound); a piece
    whose ends are not inside the row (NaN logits) reads NaN."""
    y = np.empty(knots + 1)
    for r in range(out.shape[0]):
        read_row(logits[r], R[r], out[r], knots, seg_first, seg_base, seg_length, piece_first, piece_stop, y)


@_jit
def member_stats(logits, lcols, R, r0, smooth, scol, post, colmap, f2, member, spread, curves, std,
                 knots, seg_first, seg_base, seg_length, piece_first, piece_stop):
    """Rows r0 ... r0 + k - 1 of a batch, every member's curves read and reduced in one pass.

    ``logits`` (M, n, outputs) are the network's outputs, ``lcols`` the warp logits'
    columns, R (M k, width) the decoded curves (member b's row r at b k + r), ``smooth``
    (M, k, points) the smooth parts that output column c adds from its column ``scol[c]``
    (none where it is negative). Writes the members' mean, or member ``member``'s curve
    (``member`` >= 0), plus ``post[c]`` into curves[r0 + r, colmap[c]] and, with
    ``spread``, sqrt(f2[c] sum_b (v_b - mean)^2) into std[r0 + r, colmap[c]] (two passes
    over the members, the sums in double precision)."""
    M = logits.shape[0]
    k = R.shape[0] // M
    m, nl = colmap.shape[0], lcols.shape[0]
    lg = np.empty(nl, R.dtype)
    V = np.empty((M, m), R.dtype)
    y = np.empty(knots + 1)
    for r in range(k):
        for b in range(M):
            for q in range(nl):
                lg[q] = logits[b, r0 + r, lcols[q]]
            vb = V[b]
            read_row(lg, R[b * k + r], vb, knots, seg_first, seg_base, seg_length, piece_first, piece_stop, y)
            for c in range(m):
                s = scol[c]
                if s >= 0:
                    vb[c] += smooth[b, r, s]
        for c in range(m):
            acc = 0.0
            for b in range(M):
                acc += V[b, c]
            mu = acc / M
            curves[r0 + r, colmap[c]] = (mu if member < 0 else V[member, c]) + post[c]
            if spread:
                ss = 0.0
                for b in range(M):
                    d = V[b, c] - mu
                    ss += d * d
                std[r0 + r, colmap[c]] = np.sqrt(f2[c] * ss)
