"""Hand-vectorised assembly: element kernels (einsum) and a precomputed sparse scatter.

The sparsity pattern of every element block (ZP 15x15: 12 u + 3 mu dofs, OP 15x15:
12 u + 3 p dofs, contact 6x6) is fixed, so the COO index list is built once and each
Jacobian is filled by ``np.bincount`` into the CSC data array of the reduced (free-dof)
matrix. The reduced pattern is rebuilt only when the set of constrained dofs changes
(the mu = 0 boundary switches with contact).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp


@dataclasses.dataclass(frozen=True)
class ReducedPattern:
    free: np.ndarray          # global indices of the free dofs
    sel: np.ndarray           # COO entries with free row and column
    target: np.ndarray        # their position in the CSC data array
    indices: np.ndarray
    indptr: np.ndarray
    n: int

    def matrix(self, coo_values):
        data = np.bincount(self.target, weights=coo_values[self.sel], minlength=len(self.indices))
        return sp.csc_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))


class Scatter:
    """COO index lists of all element blocks, and reduced patterns by free-dof set."""

    def __init__(self, n_dofs, dof_blocks):
        self.n_dofs = n_dofs
        rows, cols = [], []
        for dofs in dof_blocks:                     # dofs: (ne, nloc)
            nloc = dofs.shape[1]
            rows.append(np.repeat(dofs, nloc, axis=1).ravel())
            cols.append(np.tile(dofs, (1, nloc)).ravel())
        self.rows = np.concatenate(rows)
        self.cols = np.concatenate(cols)
        self._cache = {}

    def reduced(self, free_mask) -> ReducedPattern:
        key = np.packbits(free_mask).tobytes()
        pat = self._cache.get(key)
        if pat is None:
            free = np.nonzero(free_mask)[0]
            new = -np.ones(self.n_dofs, dtype=np.int64)
            new[free] = np.arange(free.size)
            r, c = new[self.rows], new[self.cols]
            sel = np.nonzero((r >= 0) & (c >= 0))[0]
            r, c = r[sel], c[sel]
            n = free.size
            # CSC: sort by column, then row; unique (col, row) pairs give the pattern
            key_rc = c.astype(np.int64) * n + r
            uniq, target = np.unique(key_rc, return_inverse=True)
            indices = (uniq % n).astype(np.int32)
            colcount = np.bincount((uniq // n).astype(np.int64), minlength=n)
            indptr = np.concatenate([[0], np.cumsum(colcount)]).astype(np.int32)
            pat = ReducedPattern(free, sel, target, indices, indptr, n)
            if len(self._cache) > 16:
                self._cache.clear()
            self._cache[key] = pat
        return pat


def scatter_vector(n, dofs, values):
    """Sum local vectors (ne, nloc) into a global vector of length n."""
    return np.bincount(dofs.ravel(), weights=values.ravel(), minlength=n)
