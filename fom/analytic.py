"""Analytic reference solutions used by the verification checks."""
from __future__ import annotations

import numpy as np


def linearised_zp_moduli(params):
    """Small-strain drained moduli of the ZP matrix without fibres (SI, Pa).

    Psi ~ (mu/2) [(I1 - 3) + (J^{-2 c2} - 1)/c2] with mu = phi c0 c1 (Eq. 8 at small g), an
    Ogden-type compressible neo-Hookean: lambda = 2 mu c2.
    """
    mu = params["phi_s_ref"] * params["c0"] * params["c1"]
    lam = 2.0 * mu * params["c2"]
    E = mu * (3 * lam + 2 * mu) / (lam + mu)
    return {"mu": mu, "lambda": lam, "K": lam + 2 * mu / 3, "E": E, "nu": lam / (2 * (lam + mu)),
            "H_A": lam + 2 * mu}


def hertz_force(E, nu, R, d):
    """Frictionless rigid flat on an elastic sphere, approach d per contact."""
    return 4.0 / 3.0 * E / (1 - nu**2) * np.sqrt(R) * np.asarray(d) ** 1.5


def confined_compression_stress(t, H, c_v, H_A, rate, t_ramp, n_terms=400):
    """Top stress of linear biphasic confined compression under a displacement ramp.

    Column 0 <= z <= H, fixed impermeable base, free-draining loaded top; the top moves
    by U(t) = rate * min(t, t_ramp). The solid displacement obeys u_t = c_v u_zz with
    u(0) = 0, u(H) = U (Terzaghi's consolidation equation); with w = u - U z/H expanded
    in sin(n pi z/H) the coefficients decay at lambda_n = c_v (n pi/H)^2, and the top
    stress is H_A du/dz(H) (the fluid pressure vanishes there). Returns compressive
    stress for rate > 0.
    """
    t = np.asarray(t, dtype=float)
    n = np.arange(1, n_terms + 1)[:, None]
    lam = c_v * (n * np.pi / H) ** 2
    beta = 2.0 * (-1.0) ** (n + 1) / (n * np.pi)
    tr = np.minimum(t, t_ramp)[None, :]
    b_ramp = -rate * beta * (1.0 - np.exp(-lam * tr)) / lam
    b = b_ramp * np.exp(-lam * np.maximum(t - t_ramp, 0.0)[None, :])
    U = rate * np.minimum(t, t_ramp)
    dudz = U / H + np.sum(b * (n * np.pi / H) * (-1.0) ** n, axis=0)
    return H_A * dudz
