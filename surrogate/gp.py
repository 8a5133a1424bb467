"""Baseline: Gaussian-process regression of curve-POD coefficients (scikit-learn).

Per output block, each of the ``per_mode`` leading coefficients gets its own GP (an
anisotropic Matérn-5/2 kernel plus a white-noise term) and the remaining ones share one:
a kernel shared by all coefficients of a block has to fit the rough trailing modes as
well and smooths the leading ones (measured on the reference campaign, 153 training
samples, compression relaxation: force NRMSE 13.6 % shared, 2.1 % with 8 per-mode GPs;
ZP volume 10.1 and 1.6 pp). ``normalize_y`` standardises every target.
"""
from __future__ import annotations

import dataclasses
import warnings

import numpy as np


@dataclasses.dataclass(frozen=True)
class GPCoefficients:
    gps: tuple                # fitted GaussianProcessRegressors
    slices: tuple             # the slice of the concatenated coefficients each one predicts

    def __call__(self, U):
        """(n, d) unit inputs -> (mean (n, k), std (n, k))."""
        U = np.atleast_2d(U)
        k = max(sl.stop for sl in self.slices)
        mean, std = np.empty((U.shape[0], k)), np.empty((U.shape[0], k))
        for gp, sl in zip(self.gps, self.slices):
            m, s = gp.predict(U, return_std=True)
            mean[:, sl] = m.reshape(U.shape[0], -1)
            std[:, sl] = np.asarray(s).reshape(U.shape[0], -1)
        return mean, std


def fit_gp(U, C, slices, seed: int = 0, restarts: int = 2, per_mode: int = 8) -> GPCoefficients:
    """GPs of the coefficients ``C`` (n, k) on unit inputs ``U`` (n, d); ``slices``: the
    columns of each output block. Inputs are never modified."""
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

    U = np.asarray(U, float)
    C = np.asarray(C, float)
    d = U.shape[1]
    parts = []
    for sl in slices:
        lead = min(per_mode, sl.stop - sl.start)
        parts += [slice(sl.start + j, sl.start + j + 1) for j in range(lead)]
        if sl.start + lead < sl.stop:
            parts.append(slice(sl.start + lead, sl.stop))
    gps = []
    for sl in parts:
        kern = (ConstantKernel(1.0, (1e-4, 1e4)) * Matern(np.ones(d), (1e-2, 1e3), nu=2.5)
                + WhiteKernel(1e-6, (1e-14, 1e-1)))
        gp = GaussianProcessRegressor(kern, normalize_y=True, n_restarts_optimizer=restarts, random_state=seed)
        y = C[:, sl]
        with warnings.catch_warnings():      # hyperparameters at a bound are expected for flat directions
            warnings.simplefilter("ignore", ConvergenceWarning)
            gp.fit(U, y[:, 0] if y.shape[1] == 1 else y)
        gps.append(gp)
    return GPCoefficients(tuple(gps), tuple(parts))
