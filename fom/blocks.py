"""Element residuals and Jacobian blocks of a mixed (displacement + scalar) field from its
point-wise pieces: the ZP's u-mu (momentum and fluid volume balance with Darcy seepage) and
the OP's u-p (momentum and the penalised volume constraint).

Pure functions of arrays at quadrature points (shapes: ne elements, nq points, nu = 12
displacement and nm = 3 scalar dofs per element, five-component notation of
:mod:`oomech.fom.spaces`). With the scalar residual

    r_m[a] = sum_q w ( sign * vol N_a - dt * Gq_a . Q )         (Q, dt: ZP only)

the blocks are K_uu = sum w Bu A55 Bu^T, K_um = sign * sum w (Bu . cof5) N^T,
K_mu = K_um^T - dt * sum w Gq dQ5 Bu^T and K_mm = -dt * sum w Gq dQG Gq^T + mass * sum w N N^T.
:func:`mixed` is the numpy reference; a numba-compiled loop computes the same (tested to
round-off) and is used when numba is importable (``OOMECH_NO_JIT=1`` switches it off).
"""
from __future__ import annotations

import numpy as np

from oomech import jit
from oomech.fom import forms


def mixed(w, Bu, Nq, P5, cof5, vol, absvol, sign, A55=None, flux=None, mass=0.0, compiled=None):
    """(ru (ne, nu), rm (ne, nm), |ru| (ne, nu), |rm| (ne, nm), K (ne, (nu + nm)^2) or None).

    ``vol``, ``absvol`` (ne, nq): the volume term of the scalar equation and its absolute
    scale; ``sign`` its sign (ZP -1, OP +1); ``A55`` (ne, nq, 5, 5) the consistent tangent
    (None: no Jacobian); ``flux`` the ZP's (Gq, Q, dQ5, dQG, dt) or None; ``mass`` the
    coefficient of the scalar-scalar mass block (OP: -1/kappa). ``compiled`` (None: when
    available) picks the implementation."""
    use = _kernel() is not None if compiled is None else compiled
    if use:
        return _compiled(w, Bu, Nq, P5, cof5, vol, absvol, sign, A55, flux, mass)
    return _numpy(w, Bu, Nq, P5, cof5, vol, absvol, sign, A55, flux, mass)


def _numpy(w, Bu, Nq, P5, cof5, vol, absvol, sign, A55, flux, mass):
    ru = np.einsum("eq,eqai,eqi->ea", w, Bu, P5)
    rm = sign * np.einsum("eq,eqa->ea", w * vol, Nq)
    au = np.einsum("eq,eqai,eqi->ea", w, np.abs(Bu), np.abs(P5))
    am = np.einsum("eq,eqa->ea", w * absvol, Nq)
    if flux is not None:
        Gq, Q, dQ5, dQG, dt = flux
        rm = rm - dt * np.einsum("eq,eqad,eqd->ea", w, Gq, Q)
        am = am + dt * np.einsum("eq,eqad,eqd->ea", w, np.abs(Gq), np.abs(Q))
    if A55 is None:
        return ru, rm, au, am, None
    wB = Bu * w[..., None, None]
    Kuu = ((wB @ A55) @ np.swapaxes(Bu, -1, -2)).sum(axis=1)
    Kum = sign * forms.contract("eqai,eqi,eqb->eab", wB, cof5, Nq)
    Kmu = Kum.transpose(0, 2, 1)
    Kmm = mass * np.einsum("eq,eqa,eqb->eab", w, Nq, Nq)
    if flux is not None:
        Kmu = Kmu - dt * forms.contract("eq,eqad,eqdj,eqbj->eab", w, Gq, dQ5, Bu)
        Kmm = Kmm - dt * forms.contract("eq,eqad,eqdc,eqbc->eab", w, Gq, dQG, Gq)
    return ru, rm, au, am, np.block([[Kuu, Kum], [Kmu, Kmm]]).reshape(Bu.shape[0], -1)


def _kernel():
    k = jit.module("oomech.fom._blocks_jit")
    return None if k is None else k.mixed


def _compiled(w, Bu, Nq, P5, cof5, vol, absvol, sign, A55, flux, mass):
    ne, _, nu, _ = Bu.shape
    nm = Nq.shape[2]
    jac = A55 is not None
    if flux is None:
        z4, z3 = np.zeros((1, 1, 1, 1)), np.zeros((1, 1, 1))
        Gq, Q, dQ5, dQG, dt, has_flux = z4, z3, z4, z4, 0.0, False
    else:
        (Gq, Q, dQ5, dQG, dt), has_flux = flux, True
    out = (np.zeros((ne, nu)), np.zeros((ne, nm)), np.zeros((ne, nu)), np.zeros((ne, nm)),
           np.zeros((ne, nu + nm, nu + nm) if jac else (1, 1, 1)))
    c = np.ascontiguousarray
    _kernel()(c(w, dtype=float), c(Bu, dtype=float), c(Nq, dtype=float), c(P5, dtype=float), c(cof5, dtype=float),
              c(vol, dtype=float), c(absvol, dtype=float), float(sign),
              c(A55, dtype=float) if jac else np.zeros((1, 1, 1, 1)), jac,
              c(Gq, dtype=float), c(Q, dtype=float), c(dQ5, dtype=float), c(dQG, dtype=float), float(dt), has_flux,
              float(mass), *out)
    ru, rm, au, am, K = out
    return ru, rm, au, am, (K.reshape(ne, -1) if jac else None)
