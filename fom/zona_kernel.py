"""Compiled point loop of the zona pellucida response (the equations of ``zona``).

:meth:`oomech.fom.zona.ZonaPellucida.response` is written as vectorised numpy over
quadrature points; it is the reference, and it is what complex-step checks use. This
module computes the same response (kinematics, the implicit viscous update, stresses,
the material and algorithmic tangents and dP/dF) point by point in one numba-compiled
loop, which avoids the dozens of temporary (points x families) arrays of the numpy form.
Each fibre sub-step is solved by Newton on the families and g together (the bordered
system, kept inside the nested scheme's safe bounds), and, where that does not converge
in ``JOINT_MAXITER`` iterations, by the reference's nested monotone scheme; the root is
unique, so both reach the same one. Results agree with the reference to round-off (tested
on random states, viscous and not, with and without the joint Newton). If numba cannot
be imported the numpy path is used.
"""
from __future__ import annotations

import functools
import logging

import numpy as np

from oomech import jit

log = logging.getLogger(__name__)

#: Voigt pairs (11, 22, 33, 12, 13, 23), as in ``tensors.VOIGT``
_VI = np.array([0, 1, 2, 0, 0, 1])
_VJ = np.array([0, 1, 2, 1, 2, 2])
_FULL = np.array([[0, 3, 4], [3, 1, 5], [4, 5, 2]])


def enabled() -> bool:
    """Whether the compiled path is used (numba importable, not switched off by
    ``OOMECH_NO_JIT=1``)."""
    if jit.switched_off():
        return False
    return _kernel() is not None


@functools.lru_cache(maxsize=None)
def _kernel():
    try:
        from oomech.fom import _zona_jit
    except ImportError:                                    # pragma: no cover
        log.info("numba not available: the ZP response runs as vectorised numpy")
        return None
    return _zona_jit.kernel


#: iterations of the joint Newton of a fibre sub-step before the nested scheme takes over
JOINT_MAXITER = 12


def response(law, F, M, w, paired, s_n, dt, rtol, maxiter, s_guess=None, F_n=None, tangent=True,
             joint_maxiter=JOINT_MAXITER):
    """Arrays (S, P, sigma, Cv, A, s, converged, iterations) for ``law`` at points
    F (n, 3, 3), M (n, nf, 3), s_n (n, nf); ``w`` (nf,) family weights. ``s_guess``
    (n, nf), e.g. the previous Newton iterate's s, warm-starts the viscous update (the
    root is unique, so only the iteration count changes). ``F_n`` (n, 3, 3), the step's
    start: the fibre sub-steps follow the stretch along the step (``ZonaPellucida.response``).
    Without ``tangent`` the tangents are not computed and Cv and A are None.
    ``joint_maxiter``: see the module docstring (0: the nested scheme alone)."""
    k = _kernel()
    n, nf = s_n.shape
    m = n if tangent else 0
    out = (np.empty((n, 3, 3)), np.empty((n, 3, 3)), np.empty((n, 3, 3)), np.empty((m, 6, 6)),
           np.empty((m, 3, 3, 3, 3)), np.empty((n, nf)), np.empty(n, dtype=np.bool_), np.zeros(n, dtype=np.int64))
    viscous = bool(law._viscous(dt))
    mat = np.array([law.phi, law.q, law.c0, law.c1, law.c2, law.c3, law.c_f, law.c_fd,
                    law.nu if np.isfinite(law.nu) else 1.0, law.beta, float(law.N), law.c_U, law.xi_U])
    k(np.ascontiguousarray(F, dtype=float), np.ascontiguousarray(M, dtype=float),
      np.ascontiguousarray(w, dtype=float), bool(paired), np.ascontiguousarray(s_n, dtype=float),
      np.ascontiguousarray(s_n if s_guess is None else s_guess, dtype=float), s_guess is not None,
      float(dt), int(law.substeps(dt)), viscous, bool(law.implicit_x()), mat, float(rtol), int(maxiter), _VI, _VJ, _FULL, *out,
      np.ascontiguousarray(F if F_n is None else F_n, dtype=float), F_n is not None, bool(tangent),
      int(joint_maxiter))
    if not tangent:
        out = out[:3] + (None, None) + out[5:]
    return out
