"""numba-compiled point loops of :mod:`oomech.fom.forms` (its numpy forms are the
reference; tested to round-off); imported only when the compiled path is used. Cached on
disk next to this file."""
import numpy as np
from numba import njit

from oomech.fom._jit_tensors import cofactor_scaled, det3


@njit(cache=True, nogil=True)
def deformation_gradient(Bu, u_loc, I5, II, JJ, F5, F):
    ne, nq, nu, nc = Bu.shape
    for e in range(ne):
        for q in range(nq):
            for c in range(nc):
                acc = I5[c]
                for a in range(nu):
                    acc += Bu[e, q, a, c] * u_loc[e, a]
                F5[e, q, c] = acc
                F[e, q, II[c], JJ[c]] = acc


@njit(cache=True, nogil=True)
def volume_map(F, II, JJ, J_out, cof5, dcof):
    nc = II.shape[0]
    Fit = np.empty((3, 3))
    for p in range(F.shape[0]):
        f = F[p]
        J = det3(f)
        cofactor_scaled(f, 1.0 / J, Fit)                  # F^{-T}
        J_out[p] = J
        for c in range(nc):
            cof5[p, c] = J * Fit[II[c], JJ[c]]
            for d in range(nc):
                dcof[p, c, d] = J * (Fit[II[c], JJ[c]] * Fit[II[d], JJ[d]] - Fit[II[c], JJ[d]] * Fit[II[d], JJ[c]])


@njit(cache=True, nogil=True)
def darcy(F, J, k, dk, G, N, ratio, aniso, II, JJ, Q, dQ5, dQG):
    nc = II.shape[0]
    C = np.empty((3, 3))
    Ci = np.empty((3, 3))
    Fit = np.empty((3, 3))
    v = np.empty(3)
    wv = np.empty(3)
    dQ = np.empty((3, 3, 3))
    N3 = np.zeros(3)
    FN = np.empty(3)
    for p in range(F.shape[0]):
        f = F[p]
        for a in range(3):
            for b in range(3):
                C[a, b] = f[0, a] * f[0, b] + f[1, a] * f[1, b] + f[2, a] * f[2, b]
        cofactor_scaled(C, 1.0 / det3(C), Ci)             # C^{-1} (symmetric)
        cofactor_scaled(f, 1.0 / det3(f), Fit)            # F^{-T}
        g0, g1 = G[p, 0], G[p, 1]
        for a in range(3):
            v[a] = Ci[a, 0] * g0 + Ci[a, 1] * g1
        for a in range(3):
            wv[a] = f[a, 0] * v[0] + f[a, 1] * v[1] + f[a, 2] * v[2]
        kJ = k[p] * J[p]
        dkJ = k[p] + J[p] * dk[p]
        for i in range(3):
            for kk in range(3):
                for L in range(3):
                    dQ[i, kk, L] = dkJ * J[p] * v[i] * Fit[kk, L] - kJ * (Ci[i, L] * wv[kk] + Fit[kk, i] * v[L])
        for i in range(2):
            Q[p, i] = kJ * v[i]
            for c in range(2):
                dQG[p, i, c] = kJ * Ci[i, c]
        if aniso:
            cr = ratio - 1.0
            N3[0], N3[1] = N[p, 0], N[p, 1]
            for a in range(3):
                FN[a] = f[a, 0] * N3[0] + f[a, 1] * N3[1]
            lam2 = FN[0] * FN[0] + FN[1] * FN[1] + FN[2] * FN[2]
            al = cr * (N3[0] * g0 + N3[1] * g1) / lam2
            for i in range(3):
                for kk in range(3):
                    for L in range(3):
                        dQ[i, kk, L] += dkJ * J[p] * al * N3[i] * Fit[kk, L] - 2.0 * kJ * al / lam2 * N3[i] * FN[kk] * N3[L]
            for i in range(2):
                Q[p, i] += kJ * al * N3[i]
                for c in range(2):
                    dQG[p, i, c] += kJ * cr / lam2 * N3[i] * N3[c]
        for i in range(2):
            for c in range(nc):
                dQ5[p, i, c] = dQ[i, II[c], JJ[c]]


@njit(cache=True, nogil=True)
def tangent55(A, s, dcof, II, JJ, out):
    """out[p, c, d] = A[p, i_c, J_c, i_d, J_d] + s[p] dcof[p, c, d] (``forms.tangent55``)."""
    nc = II.shape[0]
    for p in range(A.shape[0]):
        for c in range(nc):
            for d in range(nc):
                out[p, c, d] = A[p, II[c], JJ[c], II[d], JJ[d]] + s[p] * dcof[p, c, d]
