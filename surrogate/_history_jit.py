"""numba-compiled forward pass of one history-surrogate member at inference (the torch
modules of :mod:`oomech.surrogate.history` are the reference and train the weights);
imported only when the compiled path is used. Cached on disk next to this file.

Each history runs over its own points only (no padding), every layer and the read-out
of a point in one pass, so nothing but the states leaves the cache; histories go in
fours (the callers sort them by length), which share each load of the weights
(:func:`_gates4`), the last one to three in a pair and alone; the gates' exponentials
run in loops that vectorise (:func:`_exp_into`: numba without Intel's SVML calls the
scalar exp); a batch runs its groups in parallel threads, a few histories in the
calling thread (a thread team costs milliseconds to start, a 100-point history about
0.1 ms a layer)."""
import numpy as np
from numba import njit, prange

#: batches smaller than this run in the calling thread
PARALLEL_FROM = 16


_LOG2E = np.float32(1.4426950408889634)
_LN2_HI = np.float32(0.693145751953125)          # ln 2 split: the high part exact in float32
_LN2_LO = np.float32(1.4286068203094172e-06)


@njit(cache=True, nogil=True, fastmath=True, inline="always")
def _exp_into(v, m, bits, scale):
    """v[:m] = exp(v[:m]) in loops that vectorise: exp(x) = 2^n e^f with n = round(x / ln 2),
    |f| <= ln 2 / 2, e^f by its Taylor polynomial of degree 6 (relative error 1.2e-7), 2^n
    built in the exponent bits of ``bits`` (int32), read through ``scale`` (its float32 view)."""
    for j in range(m):
        x = min(max(v[j], np.float32(-87.0)), np.float32(88.0))
        n = np.floor(x * _LOG2E + np.float32(0.5))
        f = (x - n * _LN2_HI) - n * _LN2_LO
        v[j] = np.float32(1.0) + f * (np.float32(1.0) + f * (np.float32(0.5) + f * (np.float32(1.0 / 6.0) + f * (
            np.float32(1.0 / 24.0) + f * (np.float32(1.0 / 120.0) + f * np.float32(1.0 / 720.0))))))
        bits[j] = (np.int32(n) + np.int32(127)) << 23
    for j in range(m):
        v[j] *= scale[j]


@njit(cache=True, nogil=True, fastmath=True, inline="always")
def _gates(x, WT, g):
    """g += x WT (axpy form over four rows of WT at a time: the inner loop vectorises
    and g is loaded and stored once per four rows)."""
    n4 = x.size - x.size % 4
    for k in range(0, n4, 4):
        x0, x1, x2, x3 = x[k], x[k + 1], x[k + 2], x[k + 3]
        for j in range(g.size):
            g[j] += WT[k, j] * x0 + WT[k + 1, j] * x1 + WT[k + 2, j] * x2 + WT[k + 3, j] * x3
    for k in range(n4, x.size):
        xk = x[k]
        for j in range(g.size):
            g[j] += WT[k, j] * xk


@njit(cache=True, nogil=True, fastmath=True, inline="always")
def _gates2(xa, xb, WT, ga, gb):
    """ga += xa WT and gb += xb WT together: each row of WT is loaded once for both."""
    n4 = xa.size - xa.size % 4
    for k in range(0, n4, 4):
        a0, a1, a2, a3 = xa[k], xa[k + 1], xa[k + 2], xa[k + 3]
        b0, b1, b2, b3 = xb[k], xb[k + 1], xb[k + 2], xb[k + 3]
        for j in range(ga.size):
            w0, w1, w2, w3 = WT[k, j], WT[k + 1, j], WT[k + 2, j], WT[k + 3, j]
            ga[j] += w0 * a0 + w1 * a1 + w2 * a2 + w3 * a3
            gb[j] += w0 * b0 + w1 * b1 + w2 * b2 + w3 * b3
    for k in range(n4, xa.size):
        ak, bk = xa[k], xb[k]
        for j in range(ga.size):
            ga[j] += WT[k, j] * ak
            gb[j] += WT[k, j] * bk


@njit(cache=True, nogil=True, fastmath=True, inline="always")
def _cell(gi, gh, h, H, e, bits, scale):
    """The GRU cell's update of the state ``h`` (H,) from the gates' input and recurrent
    parts ``gi``, ``gh`` (3H,; gi is overwritten)."""
    for j in range(2 * H):                  # r, z = sigmoid(.)
        e[j] = -(gi[j] + gh[j])
    _exp_into(e, 2 * H, bits, scale)
    for j in range(2 * H):
        gi[j] = np.float32(1.0) / (np.float32(1.0) + e[j])
    for k in range(H):                      # n = tanh(.) = 2 sigmoid(2 .) - 1
        e[k] = np.float32(-2.0) * (gi[2 * H + k] + gi[k] * gh[2 * H + k])
    _exp_into(e, H, bits, scale)
    for k in range(H):
        c = np.float32(2.0) / (np.float32(1.0) + e[k]) - np.float32(1.0)
        h[k] = c + gi[H + k] * (h[k] - c)


@njit(cache=True, nogil=True, fastmath=True, inline="always")
def _readout(h, WoT, b_o, out, b, t):
    for j in range(out.shape[2]):
        acc = b_o[j]
        for k in range(h.size):
            acc += WoT[k, j] * h[k]
        out[b, t, j] = acc


@njit(cache=True, nogil=True, fastmath=True)
def _pair(X, na, nb, W0T, WiT, b_i, WhT, b_h, WoT, b_o, out, a, b):
    """Histories ``a`` and ``b`` (their first ``na``, ``nb`` points; b = a for one alone)
    through every layer (torch.nn.GRU's equations, gate order r, z, n, zero initial state)
    and the linear read-out; the points both have share each weight load."""
    layers, H, H3 = WhT.shape
    ha = np.zeros((layers, H), np.float32)
    hb = np.zeros((layers, H), np.float32)
    gia = np.empty(H3, np.float32)
    gha = np.empty(H3, np.float32)
    gib = np.empty(H3, np.float32)
    ghb = np.empty(H3, np.float32)
    e = np.empty(2 * H, np.float32)
    bits = np.empty(2 * H, np.int32)
    scale = bits.view(np.float32)
    both = min(na, nb) if b != a else 0
    for t in range(max(na, nb) if b != a else na):
        if t < both:
            for layer in range(layers):
                for j in range(H3):
                    gia[j] = b_i[layer, j]
                    gha[j] = b_h[layer, j]
                    gib[j] = b_i[layer, j]
                    ghb[j] = b_h[layer, j]
                if layer == 0:
                    _gates2(X[a, t], X[b, t], W0T, gia, gib)
                else:
                    _gates2(ha[layer - 1], hb[layer - 1], WiT[layer - 1], gia, gib)
                _gates2(ha[layer], hb[layer], WhT[layer], gha, ghb)
                _cell(gia, gha, ha[layer], H, e, bits, scale)
                _cell(gib, ghb, hb[layer], H, e, bits, scale)
            _readout(ha[layers - 1], WoT, b_o, out, a, t)
            _readout(hb[layers - 1], WoT, b_o, out, b, t)
            continue
        # one history left (the longer one, or one alone)
        if t < na:
            h, k = ha, a
        else:
            h, k = hb, b
        for layer in range(layers):
            for j in range(H3):
                gia[j] = b_i[layer, j]
                gha[j] = b_h[layer, j]
            if layer == 0:
                _gates(X[k, t], W0T, gia)
            else:
                _gates(h[layer - 1], WiT[layer - 1], gia)
            _gates(h[layer], WhT[layer], gha)
            _cell(gia, gha, h[layer], H, e, bits, scale)
        _readout(h[layers - 1], WoT, b_o, out, k, t)


@njit(cache=True, nogil=True, fastmath=True, inline="always")
def _gates4(x0, x1, x2, x3, WT, g0, g1, g2, g3):
    """g_p += x_p WT for four histories p together, four rows of WT a pass: each weight is
    loaded once for all four."""
    n4 = x0.size - x0.size % 4
    for k in range(0, n4, 4):
        a0, a1, a2, a3 = x0[k], x1[k], x2[k], x3[k]
        b0, b1, b2, b3 = x0[k + 1], x1[k + 1], x2[k + 1], x3[k + 1]
        c0, c1, c2, c3 = x0[k + 2], x1[k + 2], x2[k + 2], x3[k + 2]
        d0, d1, d2, d3 = x0[k + 3], x1[k + 3], x2[k + 3], x3[k + 3]
        for j in range(g0.size):
            w, v, u, q = WT[k, j], WT[k + 1, j], WT[k + 2, j], WT[k + 3, j]
            g0[j] += w * a0 + v * b0 + u * c0 + q * d0
            g1[j] += w * a1 + v * b1 + u * c1 + q * d1
            g2[j] += w * a2 + v * b2 + u * c2 + q * d2
            g3[j] += w * a3 + v * b3 + u * c3 + q * d3
    for k in range(n4, x0.size):
        a0, a1, a2, a3 = x0[k], x1[k], x2[k], x3[k]
        for j in range(g0.size):
            w = WT[k, j]
            g0[j] += w * a0
            g1[j] += w * a1
            g2[j] += w * a2
            g3[j] += w * a3


@njit(cache=True, nogil=True, fastmath=True)
def _quad(X, lengths, W0T, WiT, b_i, WhT, b_h, WoT, b_o, out, a):
    """Histories a .. a + 3 together over the longest one's points (the shorter ones run on
    over their zero padding, their outputs there not written): of similar lengths (the
    callers sort them), they share each load of the weights."""
    layers, H, H3 = WhT.shape
    hs = np.zeros((4, layers, H), np.float32)
    gi = np.empty((4, H3), np.float32)
    gh = np.empty((4, H3), np.float32)
    e = np.empty(2 * H, np.float32)
    bits = np.empty(2 * H, np.int32)
    scale = bits.view(np.float32)
    n = max(max(lengths[a], lengths[a + 1]), max(lengths[a + 2], lengths[a + 3]))
    for t in range(n):
        for layer in range(layers):
            for p in range(4):
                for j in range(H3):
                    gi[p, j] = b_i[layer, j]
                    gh[p, j] = b_h[layer, j]
            if layer == 0:
                _gates4(X[a, t], X[a + 1, t], X[a + 2, t], X[a + 3, t], W0T, gi[0], gi[1], gi[2], gi[3])
            else:
                _gates4(hs[0, layer - 1], hs[1, layer - 1], hs[2, layer - 1], hs[3, layer - 1], WiT[layer - 1],
                        gi[0], gi[1], gi[2], gi[3])
            _gates4(hs[0, layer], hs[1, layer], hs[2, layer], hs[3, layer], WhT[layer], gh[0], gh[1], gh[2], gh[3])
            for p in range(4):
                _cell(gi[p], gh[p], hs[p, layer], H, e, bits, scale)
        for p in range(4):
            if t < lengths[a + p]:
                _readout(hs[p, layers - 1], WoT, b_o, out, a + p, t)


@njit(cache=True, nogil=True, fastmath=True)
def _group(X, lengths, W0T, WiT, b_i, WhT, b_h, WoT, b_o, out, i, B):
    """Group ``i`` of a batch of ``B``: four histories, or the last one to three."""
    a = 4 * i
    if a + 4 <= B:
        _quad(X, lengths, W0T, WiT, b_i, WhT, b_h, WoT, b_o, out, a)
        return
    for c in range(a, B, 2):
        b = min(c + 1, B - 1)
        _pair(X, lengths[c], lengths[b], W0T, WiT, b_i, WhT, b_h, WoT, b_o, out, c, b)


@njit(cache=True, nogil=True, parallel=True)
def _parallel(X, lengths, W0T, WiT, b_i, WhT, b_h, WoT, b_o, out):
    B = X.shape[0]
    for i in prange((B + 3) // 4):
        _group(X, lengths, W0T, WiT, b_i, WhT, b_h, WoT, b_o, out, i, B)


@njit(cache=True, nogil=True)
def _serial(X, lengths, W0T, WiT, b_i, WhT, b_h, WoT, b_o, out):
    B = X.shape[0]
    for i in range((B + 3) // 4):
        _group(X, lengths, W0T, WiT, b_i, WhT, b_h, WoT, b_o, out, i, B)


def forward(X, lengths, W0T, WiT, b_i, WhT, b_h, WoT, b_o, out):
    """One member on a batch: ``X`` (B, L, features) float32, ``lengths`` (B,) the points of
    each history; the first layer's input weights transposed ``W0T`` (features, 3H), the
    other layers' ``WiT`` (layers - 1, H, 3H), the recurrent ones ``WhT`` (layers, H, 3H),
    the biases ``b_i``, ``b_h`` (layers, 3H), the read-out ``WoT`` (H, outputs) and ``b_o``;
    writes the outputs (B, L, outputs) into ``out`` up to each history's length."""
    (_parallel if X.shape[0] >= PARALLEL_FROM else _serial)(X, lengths, W0T, WiT, b_i, WhT, b_h, WoT, b_o, out)
