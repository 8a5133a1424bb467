"""Small vectorised tensor helpers on arrays of shape (..., 3, 3).

Everything works for complex input too (no abs, no conjugation), which the
complex-step derivative checks rely on. Fourth-order tensors with minor
symmetries are stored in Voigt order (11, 22, 33, 12, 13, 23) *without* factors:
``Cv[a, b] = C[I, J, K, L]`` for ``a = (I, J)``, ``b = (K, L)``.
"""
from __future__ import annotations

import numpy as np

#: Voigt index pairs
VOIGT = np.array([(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)])
_FULL_TO_VOIGT = np.array([[0, 3, 4], [3, 1, 5], [4, 5, 2]])


def det3(F):
    return (F[..., 0, 0] * (F[..., 1, 1] * F[..., 2, 2] - F[..., 1, 2] * F[..., 2, 1])
            - F[..., 0, 1] * (F[..., 1, 0] * F[..., 2, 2] - F[..., 1, 2] * F[..., 2, 0])
            + F[..., 0, 2] * (F[..., 1, 0] * F[..., 2, 1] - F[..., 1, 1] * F[..., 2, 0]))


def cofactor3(F):
    """Cofactor matrix cof F = det(F) F^{-T}."""
    c = np.empty_like(F)
    c[..., 0, 0] = F[..., 1, 1] * F[..., 2, 2] - F[..., 1, 2] * F[..., 2, 1]
    c[..., 0, 1] = F[..., 1, 2] * F[..., 2, 0] - F[..., 1, 0] * F[..., 2, 2]
    c[..., 0, 2] = F[..., 1, 0] * F[..., 2, 1] - F[..., 1, 1] * F[..., 2, 0]
    c[..., 1, 0] = F[..., 0, 2] * F[..., 2, 1] - F[..., 0, 1] * F[..., 2, 2]
    c[..., 1, 1] = F[..., 0, 0] * F[..., 2, 2] - F[..., 0, 2] * F[..., 2, 0]
    c[..., 1, 2] = F[..., 0, 1] * F[..., 2, 0] - F[..., 0, 0] * F[..., 2, 1]
    c[..., 2, 0] = F[..., 0, 1] * F[..., 1, 2] - F[..., 0, 2] * F[..., 1, 1]
    c[..., 2, 1] = F[..., 0, 2] * F[..., 1, 0] - F[..., 0, 0] * F[..., 1, 2]
    c[..., 2, 2] = F[..., 0, 0] * F[..., 1, 1] - F[..., 0, 1] * F[..., 1, 0]
    return c


def inv3(F):
    return np.swapaxes(cofactor3(F), -1, -2) / det3(F)[..., None, None]


def right_cauchy_green(F):
    return np.einsum("...ki,...kj->...ij", F, F)


def to_voigt(T):
    """Symmetric (..., 3, 3) -> (..., 6) component vector (no factors)."""
    return T[..., VOIGT[:, 0], VOIGT[:, 1]]


def from_voigt(v):
    """(..., 6) -> symmetric (..., 3, 3)."""
    return v[..., _FULL_TO_VOIGT]


def voigt4_to_full(Cv):
    """(..., 6, 6) with minor symmetries -> (..., 3, 3, 3, 3)."""
    idx = _FULL_TO_VOIGT
    return Cv[..., idx[:, :, None, None], idx[None, None, :, :]]


def sym_product_voigt(A):
    """Voigt form of (A ⊙ A)_{IJKL} = (A_IK A_JL + A_IL A_JK)/2 for symmetric A."""
    I, J = VOIGT[:, 0][:, None], VOIGT[:, 1][:, None]
    K, L = VOIGT[:, 0][None, :], VOIGT[:, 1][None, :]
    return 0.5 * (A[..., I, K] * A[..., J, L] + A[..., I, L] * A[..., J, K])


def outer_voigt(a, b):
    return a[..., :, None] * b[..., None, :]


def first_piola_tangent(F, S, Cv):
    """dP/dF (..., 3, 3, 3, 3) from S and the material tangent 2 dS/dC (Voigt).

    A_iJkL = delta_ik S_LJ + F_iI F_kK C_IJKL.
    """
    Cf = voigt4_to_full(Cv)
    A = np.einsum("...iI,...kK,...IJKL->...iJkL", F, F, Cf, optimize=True)
    eye = np.eye(3)
    A = A + eye[:, None, :, None] * np.swapaxes(S, -1, -2)[..., None, :, None, :]
    return A
