"""Strain-dependent hydraulic conductivity of the ZP (Eq. 13-14, Holmes and Mow)."""
from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class HolmesMow:
    """k(J) = k_ref ((J - phi)/(1 - phi))^alpha1 exp(alpha2 (J^2 - 1)/2), isotropic.

    For J <= phi (no pore space left) the conductivity is 0.
    """

    k_ref: float
    phi: float
    alpha1: float
    alpha2: float
    ratio: float = 1.0        # through-thickness / in-plane (1: isotropic, the paper)

    def __call__(self, J):
        return self.k_and_derivative(J)[0]

    def k_and_derivative(self, J):
        J = np.asarray(J, dtype=float)
        open_ = J > self.phi
        x = np.where(open_, (J - self.phi) / (1.0 - self.phi), 1.0)
        k = self.k_ref * x**self.alpha1 * np.exp(0.5 * self.alpha2 * (J**2 - 1.0))
        dk = k * (self.alpha1 / np.where(open_, J - self.phi, 1.0) + self.alpha2 * J)
        return np.where(open_, k, 0.0), np.where(open_, dk, 0.0)


def holmes_mow(k_ref, phi_s_ref, alpha1, alpha2, ratio=1.0) -> HolmesMow:
    """k(J) of Eq. 14; ``ratio`` makes the spatial conductivity transversely isotropic about
    the convected through-thickness direction n = F N / |F N|:
    k_sp = k(J) (I + (ratio - 1) n (x) n) (a candidate effect; see :func:`oomech.fom.forms.darcy`)."""
    return HolmesMow(float(k_ref), float(phi_s_ref), float(alpha1), float(alpha2), float(ratio))


def from_params(p) -> HolmesMow:
    """From a solver-unit parameter dict (``Parameters.solver()``)."""
    return holmes_mow(p["k_ref"], p["phi_s_ref"], p["alpha1"], p["alpha2"], p.get("k_ratio", 1.0))
