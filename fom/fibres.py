"""Fibre families of the zona pellucida (Eq. 5-6) and the local spherical frame.

Components are taken in the global orthonormal basis the deformation gradient uses;
for axisymmetric problems that is (r, z, theta).
"""
from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class FibreFamilies:
    """The discrete set of azimuths phi^i and their weights in the (1/N) sums.

    ``paired=True`` keeps one family of each pair (phi, pi - phi), which always has the
    same stretch when F has no hoop-meridian shear (axisymmetry), with weight 2/N.
    Passed to the ZP law as ``w``, it makes the pair's hoop-meridian stress entries cancel;
    stresses and the tangent components an axisymmetric formulation uses (meridian block
    and hoop-hoop) are then identical to the full set (tested).
    """

    N: int
    phi: np.ndarray
    weights: np.ndarray
    paired: bool

    @property
    def n(self) -> int:
        return len(self.phi)


def fibre_families(N: int, paired: bool = False) -> FibreFamilies:
    if N < 2 or N % 2:
        raise ValueError(f"N must be an even integer >= 2, got {N}")
    phi = 2.0 * np.pi / N * (np.arange(1, N + 1) - 0.5)
    if not paired:
        return FibreFamilies(N, phi, np.full(N, 1.0 / N), False)
    keep = np.cos(phi) > 0.0        # phi in (0, pi/2) U (3pi/2, 2pi): one of each pair
    return FibreFamilies(N, phi[keep], np.full(int(keep.sum()), 2.0 / N), True)


def inclination(t_hat, theta_a=-14.36, theta_b=22.87, gamma_1=4.641, gamma_2=88.12):
    """Fibre inclination theta(t^) from b_r in radians (Eq. 6; angles given in degrees)."""
    t_hat = np.asarray(t_hat, dtype=float)
    deg = 90.0 - gamma_1 + (gamma_1 - gamma_2) / (1.0 + np.exp(theta_a + theta_b * t_hat))
    return np.deg2rad(deg)


def inclination_from_params(t_hat, params) -> np.ndarray:
    return inclination(t_hat, params["theta_a"], params["theta_b"], params["gamma_1"], params["gamma_2"])


def spherical_frame_axisym(R, Z):
    """Local frame (b_c, b_t, b_r) at meridian points (R, Z), components (r, z, theta).

    Returns an array (..., 3, 3) whose rows are b_c (hoop), b_t (meridian tangent) and
    b_r (radial from the cell centre). The sign of b_t is immaterial for the symmetric
    fibre set.
    """
    R = np.asarray(R, dtype=float)
    Z = np.asarray(Z, dtype=float)
    rho = np.hypot(R, Z)
    er = np.stack([R / rho, Z / rho, np.zeros_like(R)], axis=-1)
    et = np.stack([-Z / rho, R / rho, np.zeros_like(R)], axis=-1)
    ec = np.broadcast_to(np.array([0.0, 0.0, 1.0]), er.shape)
    return np.stack([ec, et, er], axis=-2)


def fibre_directions(theta, frame, families: FibreFamilies):
    """Reference unit vectors M^i (..., n, 3) of Eq. 5a.

    theta: (...) inclination from b_r; frame: (..., 3, 3) rows (b_c, b_t, b_r).
    """
    theta = np.asarray(theta, dtype=float)[..., None]
    coef_c = np.sin(theta) * np.cos(families.phi)
    coef_t = np.sin(theta) * np.sin(families.phi)
    coef_r = np.cos(theta) * np.ones_like(families.phi)
    frame = np.asarray(frame, dtype=float)
    return (coef_c[..., None] * frame[..., None, 0, :]
            + coef_t[..., None] * frame[..., None, 1, :]
            + coef_r[..., None] * frame[..., None, 2, :])
