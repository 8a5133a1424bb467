"""Point-wise pieces of the weak forms (pure functions of arrays at quadrature points).

Axisymmetric five-component notation (see :mod:`oomech.fom.spaces`): a tensor T_iJ is
represented by T5 = T[F5_INDEX], a fourth-order A_iJkL by A55[c, d] = A[i_c J_c i_d J_d].

``deformation_gradient``, ``volume_map`` and ``darcy`` run a numba-compiled point loop
(:mod:`oomech.fom._forms_jit`) for real input when numba is importable and not switched
off (``OOMECH_NO_JIT=1``); their ``*_numpy`` forms are the reference, and the only path
for complex input (complex-step checks).
"""
from __future__ import annotations

import numpy as np

from oomech import jit
from oomech.fom import tensors as T
from oomech.fom.spaces import F5_INDEX, I5

_I, _J = F5_INDEX[:, 0], F5_INDEX[:, 1]
_PATHS: dict = {}


def contract(subscripts, *operands):
    """``np.einsum`` with an optimised contraction path computed once per subscripts and
    operand shapes (finding the path costs more than small contractions themselves)."""
    key = (subscripts,) + tuple(o.shape for o in operands)
    path = _PATHS.get(key)
    if path is None:
        path = _PATHS[key] = np.einsum_path(subscripts, *operands, optimize="greedy")[0]
    return np.einsum(subscripts, *operands, optimize=path)


def _compiled():
    return jit.module("oomech.fom._forms_jit")


def _use(*arrays):
    return _compiled() is not None and all(np.isrealobj(a) for a in arrays)


def deformation_gradient(Bu, u_loc):
    """F5 and the full F (..., 3, 3) from local displacement dofs (ne, 12)."""
    if not _use(Bu, u_loc) or Bu.ndim != 4:
        return deformation_gradient_numpy(Bu, u_loc)
    ne, nq = Bu.shape[:2]
    F5, F = np.empty((ne, nq, 5)), np.zeros((ne, nq, 3, 3))
    _compiled().deformation_gradient(np.ascontiguousarray(Bu, dtype=float), np.ascontiguousarray(u_loc, dtype=float),
                                     I5, _I, _J, F5, F)
    return F5, F


def deformation_gradient_numpy(Bu, u_loc):
    F5 = I5 + np.einsum("eqai,ea->eqi", Bu, u_loc)
    F = np.zeros(F5.shape[:-1] + (3, 3))
    F[..., _I, _J] = F5
    return F5, F


def to5(P):
    return P[..., _I, _J]


def to55(A):
    return A[..., _I[:, None], _J[:, None], _I[None, :], _J[None, :]]


def tangent55(A, s, dcof):
    """``to55(A) + s dcof``: a material tangent (..., 3, 3, 3, 3) in five components plus a
    pressure-like scalar (...) times the cofactor's derivative (..., 5, 5)."""
    if not _use(A, s, dcof):
        return to55(A) + s[..., None, None] * dcof
    lead = dcof.shape[:-2]
    n = int(np.prod(lead))
    out = np.empty((n, 5, 5))
    _compiled().tangent55(np.ascontiguousarray(A, dtype=float).reshape(n, 3, 3, 3, 3),
                          np.ascontiguousarray(s, dtype=float).reshape(n),
                          np.ascontiguousarray(dcof, dtype=float).reshape(n, 5, 5), _I, _J, out)
    return out.reshape(lead + (5, 5))


def volume_map(F):
    """J, the cofactor J F^{-T} (five components) and its derivative (..., 5, 5)."""
    if not _use(F):
        return volume_map_numpy(F)
    lead = F.shape[:-2]
    Ff = np.ascontiguousarray(F, dtype=float).reshape(-1, 3, 3)
    J, cof5, dcof = np.empty(Ff.shape[0]), np.empty((Ff.shape[0], 5)), np.empty((Ff.shape[0], 5, 5))
    _compiled().volume_map(Ff, _I, _J, J, cof5, dcof)
    return J.reshape(lead), cof5.reshape(lead + (5,)), dcof.reshape(lead + (5, 5))


def volume_map_numpy(F):
    J = T.det3(F)
    Fit = np.swapaxes(T.inv3(F), -1, -2)
    cof5 = J[..., None] * to5(Fit)
    a = Fit[..., _I, _J]
    b = Fit[..., _I[:, None], _J[None, :]]      # Fit_{i_c J_d}
    c = Fit[..., _I[None, :], _J[:, None]]      # Fit_{i_d J_c}
    dcof = J[..., None, None] * (a[..., :, None] * a[..., None, :] - b * c)
    return J, cof5, dcof


def darcy(F, J, k, dk, grad_mu, N=None, ratio=1.0):
    """Referential seepage term Q = k J C^{-1} Grad mu (meridian components) and derivatives.

    Returns Q (..., 2), dQ/dF5 (..., 2, 5) and dQ/dGrad mu (..., 2, 2). The Darcy flux
    in the reference configuration is -Q. With a through-thickness direction ``N``
    (..., 2) and ``ratio`` != 1 the spatial conductivity is k (I + (ratio - 1) n (x) n),
    n = F N / |F N|, which pulls back to Q = k J [C^{-1} + (ratio - 1) N (x) N / (N.C N)] Grad mu.
    """
    if not _use(F, J, k, dk, grad_mu):
        return darcy_numpy(F, J, k, dk, grad_mu, N, ratio)
    lead = F.shape[:-2]
    n = int(np.prod(lead))
    flat = lambda a, *tail: np.ascontiguousarray(np.broadcast_to(a, lead + tail), dtype=float).reshape((n,) + tail)  # noqa: E731
    aniso = N is not None and ratio != 1.0
    Q, dQ5, dQG = np.empty((n, 2)), np.empty((n, 2, 5)), np.empty((n, 2, 2))
    _compiled().darcy(flat(F, 3, 3), flat(J), flat(k), flat(dk), flat(grad_mu, 2),
                      flat(N, 2) if aniso else np.zeros((1, 2)), float(ratio), aniso, _I, _J, Q, dQ5, dQG)
    return Q.reshape(lead + (2,)), dQ5.reshape(lead + (2, 5)), dQG.reshape(lead + (2, 2))


def darcy_numpy(F, J, k, dk, grad_mu, N=None, ratio=1.0):
    Cinv = T.inv3(T.right_cauchy_green(F))
    Fit = np.swapaxes(T.inv3(F), -1, -2)
    G = np.zeros(F.shape[:-1])
    G[..., :2] = grad_mu
    v = np.einsum("...IJ,...J->...I", Cinv, G)            # C^{-1} G
    wv = np.einsum("...kB,...B->...k", F, v)              # F v
    kJ = k * J
    dkJ = k + J * dk
    # dQ_I/dF_kL = dkJ J Fit_kL v_I - kJ (Cinv_IL w_k + Fit_kI v_L)
    dQ = (dkJ * J)[..., None, None, None] * v[..., :, None, None] * Fit[..., None, :, :] \
        - kJ[..., None, None, None] * (Cinv[..., :, None, :] * wv[..., None, :, None]
                                       + np.swapaxes(Fit, -1, -2)[..., :, :, None] * v[..., None, None, :])
    Q = kJ[..., None] * v[..., :2]
    dQG = kJ[..., None, None] * Cinv[..., :2, :2]
    if N is not None and ratio != 1.0:
        c = ratio - 1.0
        N3 = np.zeros(F.shape[:-1])
        N3[..., :2] = N
        FN = np.einsum("...kL,...L->...k", F, N3)
        lam2 = np.sum(FN * FN, axis=-1)
        NG = np.sum(N3 * G, axis=-1)
        a = c * NG / lam2
        # Q_a = kJ c N (N.G) / lam2;  d lam2/dF_kL = 2 (F N)_k N_L
        dQ = dQ + ((dkJ * J * a)[..., None, None, None] * N3[..., :, None, None] * Fit[..., None, :, :]
                   - (2.0 * kJ * a / lam2)[..., None, None, None] * N3[..., :, None, None]
                   * FN[..., None, :, None] * N3[..., None, None, :])
        Q = Q + (kJ * a)[..., None] * N3[..., :2]
        dQG = dQG + (kJ * c / lam2)[..., None, None] * N3[..., :2, None] * N3[..., None, :2]
    dQ5 = dQ[..., :2, _I, _J]
    return Q, dQ5, dQG
