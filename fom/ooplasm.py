"""Ooplasm: nearly incompressible neo-Hookean solid (Eq. 15), split for a mixed u-p form.

Psi = c/2 (I1bar - 3) + kappa/2 (J - 1)^2 with I1bar = J^{-2/3} I1. With kappa/c = 1e9 a
displacement-only discretisation locks, so the law is offered in the split a
perturbed-Lagrangian (Hu-Washizu-type) mixed formulation needs:

    Pi(u, p) = int [ Psi_iso(F) + p (J - 1) - p^2 / (2 kappa) ] dV,

with the deviatoric (isochoric) first Piola stress and tangent, the pressure stress
p J F^{-T} and its tangent, and the constraint residual (J - 1) - p/kappa with its
derivative J F^{-T}. Eliminating p = kappa (J - 1) recovers Eq. 15 exactly.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from oomech.fom import tensors as T
from oomech.fom import zona_kernel


@dataclasses.dataclass(frozen=True)
class Ooplasm:
    c: float = 1e-6      # MPa (1 Pa)
    kappa: float = 1e3   # MPa (1 GPa)

    def energy(self, F):
        """Full Eq. 15 (complex-safe)."""
        J = T.det3(F)
        I1 = np.einsum("...ij,...ij->...", F, F)
        return 0.5 * self.c * (J ** (-2.0 / 3.0) * I1 - 3.0) + 0.5 * self.kappa * (J - 1.0) ** 2

    def energy_iso(self, F):
        J = T.det3(F)
        I1 = np.einsum("...ij,...ij->...", F, F)
        return 0.5 * self.c * (J ** (-2.0 / 3.0) * I1 - 3.0)

    def deviatoric(self, F):
        """P_iso = dPsi_iso/dF and A_iso = dP_iso/dF (..., 3, 3, 3, 3).

        Real float input runs through a compiled point loop when numba is available
        (:mod:`oomech.fom._ooplasm_jit`, same formulas); :meth:`deviatoric_numpy` is the
        reference (and serves complex input)."""
        F = np.asarray(F)
        if not np.iscomplexobj(F) and zona_kernel.enabled():
            from oomech.fom import _ooplasm_jit

            shape = F.shape[:-2]
            Ff = np.ascontiguousarray(F, dtype=float).reshape(-1, 3, 3)
            P = np.empty(Ff.shape)
            A = np.empty((Ff.shape[0], 3, 3, 3, 3))
            _ooplasm_jit.deviatoric(Ff, float(self.c), P, A)
            return P.reshape(shape + (3, 3)), A.reshape(shape + (3, 3, 3, 3))
        return self.deviatoric_numpy(F)

    def deviatoric_numpy(self, F):
        """:meth:`deviatoric` as vectorised numpy (the reference form)."""
        J = T.det3(F)
        Fit = np.swapaxes(T.inv3(F), -1, -2)
        I1 = np.einsum("...ij,...ij->...", F, F)
        a = self.c * J ** (-2.0 / 3.0)
        P = a[..., None, None] * (F - (I1 / 3.0)[..., None, None] * Fit)
        eye = np.eye(3)
        A = (eye[:, None, :, None] * eye[None, :, None, :]
             - 2.0 / 3.0 * np.einsum("...iJ,...kL->...iJkL", F, Fit)
             - 2.0 / 3.0 * np.einsum("...iJ,...kL->...iJkL", Fit, F)
             + (2.0 / 9.0) * I1[..., None, None, None, None] * np.einsum("...iJ,...kL->...iJkL", Fit, Fit)
             + (1.0 / 3.0) * I1[..., None, None, None, None] * np.einsum("...iL,...kJ->...iJkL", Fit, Fit))
        return P, a[..., None, None, None, None] * A

    def pressure_stress(self, F, p):
        """P_vol = p J F^{-T} and its tangent dP_vol/dF at fixed p."""
        J = T.det3(F)
        Fit = np.swapaxes(T.inv3(F), -1, -2)
        pJ = (np.asarray(p) * J)
        P = pJ[..., None, None] * Fit
        A = pJ[..., None, None, None, None] * (np.einsum("...iJ,...kL->...iJkL", Fit, Fit)
                                               - np.einsum("...iL,...kJ->...iJkL", Fit, Fit))
        return P, A

    def constraint(self, F, p):
        """Residual (J - 1) - p/kappa, its F-derivative J F^{-T} and its p-derivative -1/kappa."""
        J = T.det3(F)
        Fit = np.swapaxes(T.inv3(F), -1, -2)
        return (J - 1.0) - np.asarray(p) / self.kappa, J[..., None, None] * Fit, -1.0 / self.kappa


def ooplasm(c, kappa) -> Ooplasm:
    return Ooplasm(float(c), float(kappa))


def from_params(p) -> Ooplasm:
    return ooplasm(p["c_op"], p["kappa_op"])


@dataclasses.dataclass(frozen=True)
class MaxwellBranch:
    """A Maxwell branch on the isochoric response (a candidate effect, Simo 1987 type).

    The non-equilibrium second Piola stress Q relaxes towards zero with time tau and is
    driven by the isochoric neo-Hookean stress S_b(C) of modulus G:
    dQ/dt + Q/tau = dS_b/dt. Over a step (exact for Q, midpoint for the drive):
    Q = e^{-dt/tau} Q_n + e^{-dt/(2 tau)} (S_b - S_b,n). The branch adds P = F Q to the
    first Piola stress, with tangent delta_ik h_LJ + e^{-dt/(2 tau)} A_b, h = Q - e S_b.
    Under a held deformation Q decays exactly as exp(-t/tau).
    """
    G: float            # MPa
    tau: float          # s

    def branch(self, F, Q_n, S_n, dt):
        law = Ooplasm(self.G, 1.0)
        Pb, Ab = law.deviatoric(F)
        Sb = np.linalg.solve(F, Pb)                           # S = F^{-1} P
        e1, e2 = np.exp(-dt / self.tau), np.exp(-0.5 * dt / self.tau)
        h = e1 * Q_n - e2 * S_n
        Q = h + e2 * Sb
        P = F @ Q
        eye = np.eye(3)
        A = e2 * Ab + eye[:, None, :, None] * np.swapaxes(h, -1, -2)[..., None, :, None, :]
        return P, A, Q, Sb


def maxwell_from_params(p):
    G = float(p.get("op_visc_modulus", 0.0))
    return MaxwellBranch(G, float(p.get("op_visc_time", 10.0))) if G > 0.0 else None
