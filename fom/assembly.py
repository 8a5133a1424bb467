"""Hand-vectorised assembly: element kernels (einsum) and a precomputed sparse scatter.

The sparsity pattern of every element block (ZP 15x15: 12 u + 3 mu dofs, OP 15x15:
12 u + 3 p dofs, contact 6x6) is fixed, so the COO index list is built once and each
Jacobian is filled by ``np.bincount`` into the CSC data array of the reduced (free-dof)
matrix. The reduced pattern is rebuilt only when the set of constrained dofs changes
(the mu = 0 boundary switches with contact).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp


class ReducedPattern:
    """Sparsity pattern of the Jacobian restricted to the free dofs (CSC)."""

    def __init__(self, free, sel, target, indices, indptr, n):
        self.free, self.sel, self.target = free, sel, target
        self.indices, self.indptr, self.n = indices, indptr, n
        self._perm = None

    def matrix(self, coo_values):
        data = np.bincount(self.target, weights=coo_values[self.sel], minlength=len(self.indices))
        return sp.csc_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))

    @property
    def order(self):
        """Fill-reducing symmetric order of the free dofs (METIS nested dissection via
        pymetis), computed once per pattern; None when pymetis is not installed."""
        if self._perm is None:
            self._perm = _permuted(self)
        return self._perm[0]

    def permuted_matrix(self, coo_values):
        """K[order][:, order] assembled directly in that order (see :attr:`order`)."""
        order = self.order
        if order is None:
            return self.matrix(coo_values)
        _, target, indices, indptr = self._perm
        data = np.bincount(target, weights=coo_values[self.sel], minlength=len(indices))
        return sp.csc_matrix((data, indices, indptr), shape=(self.n, self.n))


def nested_dissection(indices, indptr, n):
    """METIS nested-dissection order of a structurally symmetric CSC/CSR pattern, or
    None if pymetis cannot be imported."""
    try:
        import pymetis
    except ImportError:                                    # pragma: no cover
        return None
    A = sp.csr_matrix((np.ones(len(indices)), indices.copy(), indptr.copy()), shape=(n, n))   # not in place
    A.setdiag(0.0)
    A.eliminate_zeros()
    perm, _ = pymetis.nested_dissection(pymetis.CSRAdjacency(A.indptr, A.indices))
    return np.asarray(perm, dtype=np.int64)


def _permuted(pat: ReducedPattern):
    order = nested_dissection(pat.indices, pat.indptr, pat.n)
    if order is None:
        return (None, None, None, None)
    inv = np.empty(pat.n, dtype=np.int64)
    inv[order] = np.arange(pat.n)
    # (row, col) of every pattern entry, mapped to the new numbering
    cols = np.repeat(np.arange(pat.n), np.diff(pat.indptr))
    r, c = inv[pat.indices], inv[cols]
    key = c * pat.n + r
    uniq, pos = np.unique(key, return_inverse=True)
    indices = (uniq % pat.n).astype(np.int32)
    colcount = np.bincount(uniq // pat.n, minlength=pat.n)
    indptr = np.concatenate([[0], np.cumsum(colcount)]).astype(np.int32)
    return (order, pos[pat.target], indices, indptr)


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
