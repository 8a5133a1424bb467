"""Acquisition scores: where new FOM samples would teach the surrogate most.

The score of a parameter set is the largest reported ensemble spread of one output
quantity over every protocol's curve (in the quantity's units). On the reference
campaign it ranks the held-out samples by their largest ZP volume error with Spearman
0.70 (``benchmarks/surrogate_error_map.py``), although it underestimates the error at
the kinks themselves.
"""
from __future__ import annotations

import numpy as np

from oomech.errors import InputError


def spread_score(model, X, quantity: str = "volume_zp", batch: int = 4096) -> np.ndarray:
    """(n,) largest spread of ``quantity`` over its blocks' points for the rows of ``X``
    (physical inputs in the model's input order); inputs outside the box are refused."""
    quantities = sorted({q for _, q in model.blocks})
    if quantity not in quantities:
        raise InputError("quantity", f"must be one of {', '.join(quantities)}, got {quantity!r}")
    if model.ensemble.members < 2:
        raise InputError("surrogate", "an ensemble of at least 2 members is needed for a spread")
    X = np.atleast_2d(np.asarray(X, float))
    out = np.empty(X.shape[0])
    for a in range(0, X.shape[0], batch):
        p = model.predict(X[a:a + batch], spread=True, check=True, precision="float64")
        out[a:a + batch] = np.max([p[k + ("std",)].max(axis=1) for k in model.blocks if k[1] == quantity], axis=0)
    return out
