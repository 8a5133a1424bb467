"""Equibiaxial extension of a radial ZP strip (Sec. 5.4): drained long-term limit.

Long-term elastic limit: fibres fully relaxed (c_fd = 0, 1/nu = 0) and fluid flow
complete (mu = 0), so the total stress is the matrix stress. A layer at normalised
thickness t^ with inclination theta(t^) is stretched by lambda along b_t and b_c and is
traction free along b_r (sigma_rr = 0). With the fibre set symmetric under
phi -> -phi and phi -> pi - phi, a diagonal F = diag(lambda, lambda, lambda_r) in
(b_c, b_t, b_r) produces no shear stress, and since sigma_rr = 0 holds in every layer,
layers are independent: each is a material-point problem for lambda_r.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from scipy import optimize

from oomech import tolerances
from oomech.errors import SolverError
from oomech.fom import fibres as fib
from oomech.fom import zona as zlaw


def _frame():
    return np.eye(3)   # rows b_c, b_t, b_r = e1, e2, e3


def layer_response(law: zlaw.ZonaPellucida, theta, lam):
    """lambda_r and J = lambda^2 lambda_r for layers of inclination theta at stretch lam.

    theta and lam broadcast. Solves S_rr(lambda_r) = 0 by Newton with bisection safeguard.
    """
    theta, lam = np.broadcast_arrays(np.asarray(theta, float), np.asarray(lam, float))
    fam = fib.fibre_families(law.N, paired=False)
    M = fib.fibre_directions(theta, np.broadcast_to(_frame(), theta.shape + (3, 3)), fam)
    s = np.ones(theta.shape + (fam.n,))
    tol = tolerances.get()

    def srr(lr):
        F = np.zeros(theta.shape + (3, 3))
        F[..., 0, 0] = lam
        F[..., 1, 1] = lam
        F[..., 2, 2] = lr
        S, Cv = law.material_tangent(F, M, fam.weights, s)
        return S[..., 2, 2], Cv[..., 2, 2] * lr          # dS_rr/dlambda_r = C_rrrr lambda_r

    lo = np.full(theta.shape, (law.phi + 1e-9) / lam**2)  # J > phi
    hi = np.full(theta.shape, 4.0)
    lr = np.ones(theta.shape) / lam
    for _ in range(tol.point_maxiter):
        f, df = srr(lr)
        lo = np.where(f < 0.0, lr, lo)
        hi = np.where(f > 0.0, lr, hi)
        with np.errstate(all="ignore"):
            trial = lr - f / df
        trial = np.where(np.isfinite(trial) & (trial > lo) & (trial < hi), trial, 0.5 * (lo + hi))
        if np.all(np.abs(trial - lr) <= tol.point_rtol * lr):
            lr = trial
            break
        lr = trial
    else:
        raise SolverError("strip layer equilibrium sigma_rr = 0 did not converge")
    return lr, lam**2 * lr


@dataclasses.dataclass(frozen=True)
class StripResult:
    stretch: float
    t_hat: np.ndarray            # reference normalised thickness
    t_hat_current: np.ndarray    # normalised current thickness
    theta_deg: np.ndarray        # theta(t^)
    J: np.ndarray                # J over t^ at `stretch`
    stretches: np.ndarray        # lambda grid for the volume curve
    volume: np.ndarray           # strip V/V0 vs lambda, theta(t^) graded
    volume_uniform: dict         # {"theta_int"|"theta_min"|"theta_ext": V/V0 vs lambda}
    theta_grid_deg: np.ndarray   # material-point scan of J(theta) at `stretch`
    J_theta: np.ndarray
    theta_min_deg: float         # theta of largest volume loss at a material point
    J_min: float
    J_int: float
    J_ext: float
    valley_J: float              # minimum of J over t^


def strip_benchmark(law: zlaw.ZonaPellucida, theta_params: dict, stretch=1.2, n_layers=401,
                    stretches=None) -> StripResult:
    law = dataclasses.replace(law, c_fd=0.0, nu=np.inf)   # long-term elastic limit
    t_hat = np.linspace(0.0, 1.0, n_layers)
    theta = fib.inclination(t_hat, **theta_params)
    lr, J = layer_response(law, theta, stretch)
    # current normalised thickness: cumulative lambda_r (trapezoid)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (lr[1:] + lr[:-1]) * np.diff(t_hat))])
    t_cur = cum / cum[-1]
    if stretches is None:
        stretches = np.linspace(1.0, max(stretch, 1.3), 31)
    vol = np.array([np.trapezoid(layer_response(law, theta, l)[1], t_hat) for l in stretches])
    theta_grid = np.linspace(0.0, 90.0, 361)
    J_theta = layer_response(law, np.deg2rad(theta_grid), stretch)[1]
    k = int(np.argmin(J_theta))
    lo_, hi_ = theta_grid[max(k - 1, 0)], theta_grid[min(k + 1, len(theta_grid) - 1)]
    res = optimize.minimize_scalar(lambda d: float(layer_response(law, np.deg2rad(d), stretch)[1]),
                                   bounds=(lo_, hi_), method="bounded", options={"xatol": 1e-8})
    theta_min = float(res.x)
    th_int, th_ext = float(theta[0]), float(theta[-1])
    uniform = {}
    for name, th in (("theta_int", th_int), ("theta_min", np.deg2rad(theta_min)), ("theta_ext", th_ext)):
        uniform[name] = np.array([float(layer_response(law, th, l)[1]) for l in stretches])
    return StripResult(
        stretch=float(stretch), t_hat=t_hat, t_hat_current=t_cur, theta_deg=np.rad2deg(theta), J=J,
        stretches=np.asarray(stretches), volume=vol, volume_uniform=uniform,
        theta_grid_deg=theta_grid, J_theta=J_theta, theta_min_deg=theta_min, J_min=float(res.fun),
        J_int=float(layer_response(law, th_int, stretch)[1]),
        J_ext=float(layer_response(law, th_ext, stretch)[1]), valley_J=float(J.min()))
