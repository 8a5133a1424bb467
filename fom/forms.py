"""Point-wise pieces of the weak forms (pure functions of arrays at quadrature points).

Axisymmetric five-component notation (see :mod:`oomech.fom.spaces`): a tensor T_iJ is
represented by T5 = T[F5_INDEX], a fourth-order A_iJkL by A55[c, d] = A[i_c J_c i_d J_d].
"""
from __future__ import annotations

import numpy as np

from oomech.fom import tensors as T
from oomech.fom.spaces import F5_INDEX, I5

_I, _J = F5_INDEX[:, 0], F5_INDEX[:, 1]


def deformation_gradient(Bu, u_loc):
    """F5 and the full F (..., 3, 3) from local displacement dofs (ne, 12)."""
    F5 = I5 + np.einsum("eqai,ea->eqi", Bu, u_loc)
    F = np.zeros(F5.shape[:-1] + (3, 3))
    F[..., _I, _J] = F5
    return F5, F


def to5(P):
    return P[..., _I, _J]


def to55(A):
    return A[..., _I[:, None], _J[:, None], _I[None, :], _J[None, :]]


def volume_map(F):
    """J, the cofactor J F^{-T} (five components) and its derivative (..., 5, 5)."""
    J = T.det3(F)
    Fit = np.swapaxes(T.inv3(F), -1, -2)
    cof5 = J[..., None] * to5(Fit)
    a = Fit[..., _I, _J]
    b = Fit[..., _I[:, None], _J[None, :]]      # Fit_{i_c J_d}
    c = Fit[..., _I[None, :], _J[:, None]]      # Fit_{i_d J_c}
    dcof = J[..., None, None] * (a[..., :, None] * a[..., None, :] - b * c)
    return J, cof5, dcof


def darcy(F, J, k, dk, grad_mu):
    """Referential seepage term Q = k J C^{-1} Grad mu (meridian components) and derivatives.

    Returns Q (..., 2), dQ/dF5 (..., 2, 5) and dQ/dGrad mu (..., 2, 2). The Darcy flux
    in the reference configuration is -Q.
    """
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
    dQ5 = dQ[..., :2, _I, _J]
    Q = kJ[..., None] * v[..., :2]
    return Q, dQ5, kJ[..., None, None] * Cinv[..., :2, :2]
