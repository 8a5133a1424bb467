"""Proper orthogonal decomposition of field snapshots.

A free function: the snapshot matrix (snapshots x dofs) is never modified; the result is
a named tuple of the orthonormal modes (rows), all singular values and the energy kept.
Truncation keeps the fewest modes whose energy fraction reaches ``energy``. Optional dof
weights give a weighted inner product (modes orthonormal in it).
"""
from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class PODResult:
    modes: np.ndarray             # (k, n_dof), orthonormal rows (in the weighted inner product)
    singular_values: np.ndarray   # all of them
    energy: float                 # fraction of the snapshot energy captured by the k modes

    @property
    def k(self) -> int:
        return self.modes.shape[0]

    def project(self, X, weights=None) -> np.ndarray:
        X = np.asarray(X, float)
        return (X * weights) @ self.modes.T if weights is not None else X @ self.modes.T

    def reconstruct(self, A) -> np.ndarray:
        return np.asarray(A, float) @ self.modes


def captured_energy(singular_values, k: int) -> float:
    """Fraction of the snapshot energy in the first k modes, sum_{j<=k} s_j^2 / sum_j s_j^2
    (1 for all-zero snapshots): what :func:`pod` truncates by, recomputable from a file's
    singular values."""
    s2 = np.asarray(singular_values, float) ** 2
    total = float(s2.sum())
    return float(s2[:k].sum() / total) if total > 0.0 else 1.0


def pod(snapshots, energy: float = 1.0 - 1e-8, max_modes: int | None = None, weights=None) -> PODResult:
    """POD of the rows of ``snapshots``; ``weights`` (n_dof,) > 0 define the inner product."""
    X = np.asarray(snapshots, float)
    if X.ndim != 2:
        raise ValueError(f"snapshots must be (snapshots, dofs), got shape {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ValueError("snapshots contain non-finite values")
    sw = np.sqrt(weights) if weights is not None else None
    Y = X * sw if sw is not None else X
    _, s, Vt = np.linalg.svd(Y, full_matrices=False)
    e = np.cumsum(s ** 2)
    total = e[-1] if e.size and e[-1] > 0 else 0.0
    if total == 0.0:
        return PODResult(np.zeros((1, X.shape[1])), s, 1.0)
    k = int(np.searchsorted(e / total, energy) + 1)
    k = min(k, Vt.shape[0], max_modes or Vt.shape[0])
    modes = Vt[:k] / sw if sw is not None else Vt[:k].copy()
    return PODResult(modes, s.copy(), captured_energy(s, k))
