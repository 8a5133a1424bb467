"""Baseline: Gaussian-process regression of curve-POD coefficients (scikit-learn).

One GP per output block with an anisotropic Matérn-5/2 kernel plus a white-noise term,
shared by that block's coefficients (``normalize_y`` standardises each of them).
"""
from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class GPCoefficients:
    gps: tuple                # one fitted GaussianProcessRegressor per block
    slices: tuple             # slice of the concatenated coefficients for each block

    def __call__(self, U):
        """(n, d) unit inputs -> (mean (n, k), std (n, k))."""
        U = np.atleast_2d(U)
        k = self.slices[-1].stop
        mean, std = np.empty((U.shape[0], k)), np.empty((U.shape[0], k))
        for gp, sl in zip(self.gps, self.slices):
            m, s = gp.predict(U, return_std=True)
            mean[:, sl] = m.reshape(U.shape[0], -1)
            std[:, sl] = np.asarray(s).reshape(U.shape[0], -1)
        return mean, std


def fit_gp(U, C, slices, seed: int = 0, restarts: int = 2) -> GPCoefficients:
    import warnings

    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

    U = np.asarray(U, float)
    d = U.shape[1]
    gps = []
    for sl in slices:
        kern = (ConstantKernel(1.0, (1e-4, 1e4)) * Matern(np.ones(d), (1e-2, 1e3), nu=2.5)
                + WhiteKernel(1e-6, (1e-14, 1e-1)))
        gp = GaussianProcessRegressor(kern, normalize_y=True, n_restarts_optimizer=restarts, random_state=seed)
        with warnings.catch_warnings():      # hyperparameters at a bound are expected for flat directions
            warnings.simplefilter("ignore", ConvergenceWarning)
            gp.fit(U, np.asarray(C, float)[:, sl])
        gps.append(gp)
    return GPCoefficients(tuple(gps), tuple(slices))
