"""numba-compiled warped read (the arithmetic of :class:`oomech.surrogate.warp.Reader`);
imported only by :func:`oomech.surrogate.warp.compiled`, so numba is imported at first
use. Per row: the knot values, then the positions, then the reads, each one loop instead
of a numpy pass per step (about 6 times faster for a single prediction, 1.5 times for
large batches); compiled code is cached on disk next to this file."""
import numpy as np
from numba import njit

_jit = njit(cache=True, nogil=True)


@_jit
def read(logits, R, out, knots, col_knot, col_frac, col_base, col_length):
    """out[r, c] = R[r] read by linear interpolation at point c's warped position.

    The S (K + 1) knot values of a row are, per segment j, the cumulative sums of the
    softmax of its K = ``knots`` logits (columns j K ... j K + K - 1 of ``logits``), 0
    first and 1 last. Point c's position in R's columns is col_base[c] + col_length[c]
    (y_q (1 - f) + y_(q+1) f), q = ``col_knot[c]`` the index of the knot value below it
    and f = ``col_frac[c]`` its fraction of the piece (:func:`oomech.surrogate.warp.
    _segment_grid`); the base is its grid's first column plus its segment's start.
    Indices derived from positions are unsigned (no negative-index wraparound)."""
    n, m = out.shape
    K = knots
    S = logits.shape[1] // K
    y = np.empty(S * (K + 1))
    pos = np.empty(m)
    for r in range(n):
        lr, Rr, orow = logits[r], R[r], out[r]
        for j in range(S):
            a, b = j * K, j * (K + 1)
            mx = np.float64(lr[a])
            for i in range(1, K):
                mx = max(mx, np.float64(lr[a + i]))
            tot = 0.0
            for i in range(K):
                e = np.exp(np.float64(lr[a + i]) - mx)
                y[b + i + 1] = e
                tot += e
            y[b] = 0.0
            acc = 0.0
            for i in range(1, K):
                acc += y[b + i] / tot
                y[b + i] = acc
            y[b + K] = 1.0
        for c in range(m):
            q = col_knot[c]
            f = col_frac[c]
            pos[c] = col_base[c] + col_length[c] * (y[q] * (1.0 - f) + y[q + np.uint32(1)] * f)
        last = np.float64(Rr.shape[0] - 1)
        for c in range(m):
            p = pos[c]
            if not (p >= 0.0 and p < last):          # never outside the row, even for NaN logits
                orow[c] = np.nan
                continue
            i0 = np.uint32(p)                        # positions are >= 0: truncation is the floor
            t = p - np.float64(i0)
            lo = Rr[i0]
            orow[c] = lo + t * (Rr[i0 + np.uint32(1)] - lo)
