"""Compaction barrier U(J) of the ZP energy (Eq. 8a).

The paper requires a term "active only when J -> phi_s^ref" to enforce the compaction
limit but does not give its form. We use, with the pore-space fraction
xi = (J - phi)/(1 - phi) and t = xi / xi_U,

    U(J) = c_U <1 - t>^3 / t,

which is exactly zero for xi >= xi_U (so the calibrated response is untouched in the
physiological range), C2-continuous at the onset, and tends to +inf as J -> phi.
Defaults: c_U = c0, xi_U = 0.05 (onset at J = 0.145 for phi = 0.1).
"""
from __future__ import annotations

import numpy as np


def barrier(J, phi, c_U, xi_U):
    """Return U, dU/dJ, d2U/dJ2 (complex-safe in J)."""
    scale = 1.0 / ((1.0 - phi) * xi_U)
    t = (J - phi) * scale
    active = np.real(t) < 1.0
    t_safe = np.where(active, t, 1.0)
    a = 1.0 - t_safe
    U = np.where(active, c_U * a**3 / t_safe, 0.0)
    dU_dt = np.where(active, c_U * (-3.0 * a**2 / t_safe - a**3 / t_safe**2), 0.0)
    d2U_dt2 = np.where(active, c_U * (6.0 * a / t_safe + 6.0 * a**2 / t_safe**2 + 2.0 * a**3 / t_safe**3), 0.0)
    return U, dU_dt * scale, d2U_dt2 * scale**2
