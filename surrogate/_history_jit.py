"""numba-compiled forward pass of one history-surrogate member at inference (the torch
modules of :mod:`oomech.surrogate.history` are the reference and train the weights);
imported only when the compiled path is used. Cached on disk next to this file.

Each history runs over its own points only (no padding), every layer and the read-out
of a point in one pass, so nothing but the states leaves the cache; a batch runs its
histories in parallel threads, a few histories in the calling thread (a thread team costs
milliseconds to start, a 100-point history about 0.1 ms a layer)."""
import numpy as np
from numba import njit, prange

#: batches smaller than this run in the calling thread
PARALLEL_FROM = 16


@njit(cache=True, nogil=True, fastmath=True, inline="always")
def _sigmoid(x):
    return np.float32(1.0) / (np.float32(1.0) + np.exp(-x))


@njit(cache=True, nogil=True, fastmath=True, inline="always")
def _gates(x, WT, g):
    """g += x WT (axpy form over the rows of WT: the inner loop vectorises)."""
    for k in range(x.size):
        xk = x[k]
        for j in range(g.size):
            g[j] += WT[k, j] * xk


@njit(cache=True, nogil=True, fastmath=True)
def _one(X, n, W0T, WiT, b_i, WhT, b_h, WoT, b_o, out, b):
    """History ``b``'s first ``n`` points through every layer (torch.nn.GRU's equations,
    gate order r, z, n, zero initial state) and the linear read-out."""
    layers, H, H3 = WhT.shape
    h = np.zeros((layers, H), np.float32)
    gi = np.empty(H3, np.float32)
    gh = np.empty(H3, np.float32)
    for t in range(n):
        for layer in range(layers):
            for j in range(H3):
                gi[j] = b_i[layer, j]
                gh[j] = b_h[layer, j]
            if layer == 0:
                _gates(X[b, t], W0T, gi)
            else:
                _gates(h[layer - 1], WiT[layer - 1], gi)
            _gates(h[layer], WhT[layer], gh)
            for k in range(H):
                r = _sigmoid(gi[k] + gh[k])
                z = _sigmoid(gi[H + k] + gh[H + k])
                c = np.tanh(gi[2 * H + k] + r * gh[2 * H + k])
                h[layer, k] = c + z * (h[layer, k] - c)
        for j in range(out.shape[2]):
            acc = b_o[j]
            for k in range(H):
                acc += WoT[k, j] * h[layers - 1, k]
            out[b, t, j] = acc


@njit(cache=True, nogil=True, parallel=True)
def _parallel(X, lengths, W0T, WiT, b_i, WhT, b_h, WoT, b_o, out):
    for b in prange(X.shape[0]):
        _one(X, lengths[b], W0T, WiT, b_i, WhT, b_h, WoT, b_o, out, b)


@njit(cache=True, nogil=True)
def _serial(X, lengths, W0T, WiT, b_i, WhT, b_h, WoT, b_o, out):
    for b in range(X.shape[0]):
        _one(X, lengths[b], W0T, WiT, b_i, WhT, b_h, WoT, b_o, out, b)


def forward(X, lengths, W0T, WiT, b_i, WhT, b_h, WoT, b_o, out):
    """One member on a batch: ``X`` (B, L, features) float32, ``lengths`` (B,) the points of
    each history; the first layer's input weights transposed ``W0T`` (features, 3H), the
    other layers' ``WiT`` (layers - 1, H, 3H), the recurrent ones ``WhT`` (layers, H, 3H),
    the biases ``b_i``, ``b_h`` (layers, 3H), the read-out ``WoT`` (H, outputs) and ``b_o``;
    writes the outputs (B, L, outputs) into ``out`` up to each history's length."""
    (_parallel if X.shape[0] >= PARALLEL_FROM else _serial)(X, lengths, W0T, WiT, b_i, WhT, b_h, WoT, b_o, out)
