"""POD of response curves: each output block compressed to a few coefficients.

A block (samples x points) is centred by its training mean and scaled by one number, its
RMS deviation, so that blocks of different units weigh alike; the basis is the leading
right singular vectors, kept until the discarded energy falls below ``1 - energy``.

Two absolute numbers in the block's own units keep a nearly constant block (the OP volume
of an incompressible ooplasm varies by about 1e-6) from being fitted down to its
round-off: ``floor`` bounds the scale from below, so a block whose variation is below
the floor weighs less in the network's loss, and modes are kept only until the RMS of
what is discarded falls below ``atol``.

Coefficients are the scaled curves projected on the orthonormal basis, so an error in
coefficients is the same error in scaled curves (plus the truncation).
"""
from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class CurvePOD:
    mean: np.ndarray          # (points,)
    scale: float
    basis: np.ndarray         # (modes, points), orthonormal rows
    singular_values: np.ndarray   # all of them, for decay plots

    @property
    def modes(self) -> int:
        return self.basis.shape[0]

    def encode(self, Y) -> np.ndarray:
        return ((np.asarray(Y, float) - self.mean) / self.scale) @ self.basis.T

    def decode(self, C) -> np.ndarray:
        C = np.asarray(C)
        B = self.basis.astype(C.dtype, copy=False) if C.dtype == np.float32 else self.basis
        return self.mean.astype(C.dtype, copy=False) + C.dtype.type(self.scale) * (C @ B)


def fit_curve_pod(Y, energy: float = 1.0 - 1e-7, max_modes: int | None = None, floor: float = 0.0,
                  atol: float = 0.0) -> CurvePOD:
    """POD basis of the rows of ``Y`` (never modified); ``floor`` and ``atol`` in Y's units."""
    Y = np.asarray(Y, float)
    if Y.ndim != 2 or Y.shape[0] < 1:
        raise ValueError(f"need a (samples, points) matrix, got shape {Y.shape}")
    if not (floor >= 0.0 and atol >= 0.0):
        raise ValueError(f"floor and atol must be >= 0, got {floor}, {atol}")
    mean = Y.mean(axis=0)
    Z = Y - mean
    rms = float(np.sqrt(np.mean(Z ** 2)))
    if not rms > 0.0:                   # a constant block: the mean is exact, one zero mode
        return CurvePOD(mean, 1.0, np.zeros((1, Y.shape[1])), np.zeros(min(Y.shape)))
    scale = max(rms, float(floor))
    _, s, Vt = np.linalg.svd(Z / scale, full_matrices=False)
    e = np.cumsum(s ** 2)
    total = e[-1] if e.size and e[-1] > 0 else 1.0
    # discarded energy allowed: the relative part, or an RMS of atol over every entry
    allowed = max((1.0 - energy) * total, Z.size * (atol / scale) ** 2)
    m = int(np.searchsorted(e, total - allowed) + 1) if e.size else 0
    m = min(m, Vt.shape[0])
    if max_modes is not None:
        m = min(m, max_modes)
    return CurvePOD(mean, scale, Vt[:max(m, 1)].copy(), s)
