"""Thread pools of the BLAS libraries during a time-marching solve.

A step of the FOM or of the POD-Galerkin ROM is a few hundred small dense products
(element blocks, a reduced Jacobian of order 100); a multi-threaded BLAS spends more on
waking and synchronising its threads than on them, and far more when other processes
share the cores (a campaign, a Dask worker beside it). :func:`limited` caps the BLAS
pools with threadpoolctl (a scikit-learn dependency) and is a no-op without it.
"""
from __future__ import annotations

import contextlib


@contextlib.contextmanager
def limited(n: int | None):
    """BLAS thread pools capped at ``n`` inside the block (``None``: unchanged)."""
    if n is None:
        yield
        return
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:            # pragma: no cover - threadpoolctl comes with scikit-learn
        yield
        return
    with threadpool_limits(limits=int(n), user_api="blas"):
        yield
