"""numba-compiled element loop of :func:`oomech.fom.blocks.mixed` (its numpy form is the
reference); imported only when the compiled path is used. Cached on disk next to this file."""
import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def mixed(w, Bu, Nq, P5, cof5, vol, absvol, sign, A55, jac, Gq, Q, dQ5, dQG, dt, has_flux, mass,
          ru, rm, au, am, K):
    ne, nq, nu, nc = Bu.shape
    nm = Nq.shape[2]
    BA = np.empty((nu, nc))
    for e in range(ne):
        for q in range(nq):
            wq = w[e, q]
            for a in range(nu):
                acc = 0.0
                aacc = 0.0
                for i in range(nc):
                    acc += Bu[e, q, a, i] * P5[e, q, i]
                    aacc += abs(Bu[e, q, a, i]) * abs(P5[e, q, i])
                ru[e, a] += wq * acc
                au[e, a] += wq * aacc
            for a in range(nm):
                r = sign * vol[e, q] * Nq[e, q, a]
                ar = absvol[e, q] * Nq[e, q, a]
                if has_flux:
                    f = 0.0
                    af = 0.0
                    for d in range(Q.shape[2]):
                        f += Gq[e, q, a, d] * Q[e, q, d]
                        af += abs(Gq[e, q, a, d]) * abs(Q[e, q, d])
                    r -= dt * f
                    ar += dt * af
                rm[e, a] += wq * r
                am[e, a] += wq * ar
            if not jac:
                continue
            # K_uu += w Bu A55 Bu^T
            for a in range(nu):
                for d in range(nc):
                    acc = 0.0
                    for c in range(nc):
                        acc += Bu[e, q, a, c] * A55[e, q, c, d]
                    BA[a, d] = wq * acc
            for a in range(nu):
                for b in range(nu):
                    acc = 0.0
                    for d in range(nc):
                        acc += BA[a, d] * Bu[e, q, b, d]
                    K[e, a, b] += acc
            # K_um = sign w (Bu . cof5) N^T and its transpose into K_mu
            for a in range(nu):
                bc = 0.0
                for i in range(nc):
                    bc += Bu[e, q, a, i] * cof5[e, q, i]
                for b in range(nm):
                    v = sign * wq * bc * Nq[e, q, b]
                    K[e, a, nu + b] += v
                    K[e, nu + b, a] += v
            for a in range(nm):
                for b in range(nm):
                    K[e, nu + a, nu + b] += mass * wq * Nq[e, q, a] * Nq[e, q, b]
            if has_flux:
                nd = Q.shape[2]
                for a in range(nm):
                    # K_mu -= dt w Gq_a dQ5 Bu^T;  K_mm -= dt w Gq_a dQG Gq^T
                    for j in range(nc):
                        gd = 0.0
                        for d in range(nd):
                            gd += Gq[e, q, a, d] * dQ5[e, q, d, j]
                        BA[a, j] = gd
                    for b in range(nu):
                        acc = 0.0
                        for j in range(nc):
                            acc += BA[a, j] * Bu[e, q, b, j]
                        K[e, nu + a, b] -= dt * wq * acc
                    for b in range(nm):
                        acc = 0.0
                        for d in range(nd):
                            for c in range(nd):
                                acc += Gq[e, q, a, d] * dQG[e, q, d, c] * Gq[e, q, b, c]
                        K[e, nu + a, nu + b] -= dt * wq * acc
