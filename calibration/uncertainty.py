"""Parameter uncertainty and identifiability at the optimum.

Laplace approximation in unit coordinates, Cov = s^2 (J^T W J)^-1, with the residuals'
serial correlation taken into account: dense force curves are strongly autocorrelated,
so each quantity's residuals count as n_eff = n (1 - rho) / (1 + rho) independent ones
(rho = lag-1 autocorrelation; AR(1) effective sample size), W down-weights them by
n_eff / n, and s^2 = sum(W r^2) / (sum n_eff - p). Profiles re-optimise the other free
parameters along a grid of each one; a parameter whose 95 % profile interval
(Delta chi^2 = 3.84 on the same scale) reaches the box on both sides is reported as not
identifiable, on one side as bounded on one side only.

A mean curve of a few scattered specimens carries a sampling error the sensor noise does
not show: :func:`specimen_spread` carries each specimen's deviation from the mean curve
through the Gauss-Newton step at the optimum (a linearised jackknife over specimens),
which gives the covariance of the estimate under resampling of the specimens.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from scipy import stats
from scipy.optimize import least_squares

from oomech.calibration.models import members, surrogate_model
from oomech.calibration.search import least_squares_from

CHI2_95 = 3.841458820694124


def lag1(r) -> float:
    r = np.asarray(r, float) - np.mean(r)
    den = np.sum(r * r)
    return float(np.sum(r[1:] * r[:-1]) / den) if den > 0 and r.size > 2 else 0.0


#: measurement uncertainty floor of one image volume (V/V0): outlines from pixelised
#: images carry systematic errors of this order (0.3 pp), which the residuals of a few
#: images cannot reveal
VOLUME_SD = 0.003


def block_sizes(objective, targets):
    return [b[0] for b in _blocks(objective, targets)]


def _blocks(objective, targets):
    """(n, residual scale c, quantity) of each residual block (r = c (q_model - q_exp))."""
    out = []
    for t in targets:
        for q in objective.quantities:
            d = {"force": t.force, "volume_zp": t.volume_zp, "volume_op": t.volume_op}[q]
            ok = np.isfinite(d)
            n = int(ok.sum())
            out.append((n, float(np.sqrt(objective.weight(q, d[ok]) / (n * np.max(np.abs(d[ok]))))), q))
    return out


@dataclasses.dataclass(frozen=True)
class Laplace:
    cov_u: np.ndarray
    sd_u: np.ndarray
    correlation: np.ndarray
    s2: float                     # residual variance on the W scale
    n_eff: float
    rho: tuple                    # lag-1 autocorrelation per residual block
    weights: np.ndarray           # per residual: n_eff / n of its block
    row_weights: np.ndarray       # per residual: (n_eff / n) / s2 of its block (chi^2 = sum row_weights r^2)


@dataclasses.dataclass(frozen=True)
class NoiseModel:
    """Per-residual weights of the likelihood: chi^2 = sum(row_weights r^2)."""
    weights: np.ndarray           # per residual: n_eff / n of its block
    row_weights: np.ndarray       # per residual: (n_eff / n) / s2 of its block
    rho: tuple                    # lag-1 autocorrelation per residual block
    n_eff: float


def noise_model(r, objective, targets, volume_sd: float = VOLUME_SD) -> NoiseModel:
    """Each residual block (target x quantity) has its own variance, estimated from its
    residuals ``r`` (per point), never below the measurement floor (image volumes:
    ``volume_sd``), and counts as its AR(1) effective number of independent points."""
    r = np.asarray(r, float)
    w = np.empty_like(r)
    lam = np.empty_like(r)
    rhos, n_eff, a = [], 0.0, 0
    for n, c, q in _blocks(objective, targets):
        rb = r[a:a + n]
        rho = min(max(lag1(rb), 0.0), 0.999)
        ne = max(n * (1 - rho) / (1 + rho), 1.0)
        floor = (c * volume_sd) ** 2 if q.startswith("volume") else 0.0
        s2_b = max(float(np.mean(rb ** 2)), floor, 1e-300)
        w[a:a + n] = ne / n
        lam[a:a + n] = (ne / n) / s2_b
        rhos.append(rho)
        n_eff += ne
        a += n
    return NoiseModel(w, lam, tuple(rhos), n_eff)


def laplace(fit, objective, targets, volume_sd: float = VOLUME_SD) -> Laplace:
    """Cov = (J^T Lambda J)^-1 with the weights of :func:`noise_model` at the fit's residuals."""
    r, J = fit.residuals, fit.jacobian
    nm = noise_model(r, objective, targets, volume_sd)
    p = J.shape[1]
    s2 = float(np.sum(nm.weights * r ** 2) / max(nm.n_eff - p, 1.0))
    H = J.T @ (nm.row_weights[:, None] * J)
    cov = np.linalg.pinv(H)
    sd = np.sqrt(np.clip(np.diag(cov), 0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    return Laplace(cov, sd, corr, s2, nm.n_eff, nm.rho, nm.weights, nm.row_weights)


@dataclasses.dataclass(frozen=True)
class Profile:
    name: str
    grid: np.ndarray              # unit coordinates
    delta_chi2: np.ndarray        # (objective_profile - objective_min) / (s2 * scale)
    interval_u: tuple             # 95 % interval in unit coordinates (clipped to the box)
    status: str                   # identifiable | bounded on one side | not identifiable


def member_spread(surrogate, targets, space, objective, fit) -> np.ndarray:
    """Covariance (unit coordinates) of the optima of the individual ensemble members,
    started from the ensemble optimum: the surrogate's own error carried to the parameters."""
    M = members(surrogate)
    if M < 2:
        return np.zeros((fit.u.size, fit.u.size))
    U = np.array([least_squares_from(surrogate_model(surrogate, targets, space, member=m), objective, fit.u).x
                  for m in range(M)])
    return np.atleast_2d(np.cov(U, rowvar=False))


def profiles(model, objective, fit, lap: Laplace, points: int = 5, max_nfev: int = 60) -> list:
    """Profile of each free parameter (the others re-optimised by least squares), on a grid
    around the optimum scaled by the Laplace sd plus ``points`` spread over the box."""
    p = fit.u.size
    sq = np.sqrt(lap.row_weights)
    chi2_min = float(np.sum(lap.row_weights * fit.residuals ** 2))
    out = []
    for j in range(p):
        local = fit.u[j] + max(lap.sd_u[j], 1e-6) * np.array([-6, -4, -3, -2, -1, 0, 1, 2, 3, 4, 6])
        grid = np.unique(np.clip(np.concatenate([np.linspace(-1.0, 1.0, points), local, [fit.u[j]]]), -1, 1))
        vals = []
        others = [i for i in range(p) if i != j]
        for g in grid:
            def res(v, g=g):
                u = fit.u.copy()
                u[j] = g
                u[others] = v
                return sq * objective.residuals(model.targets, model.predict(u[None, :]))[0]
            if others:
                r = least_squares(res, fit.u[others], bounds=(-1, 1), method="trf", diff_step=1e-4, max_nfev=max_nfev)
                vals.append(float(np.sum(r.fun ** 2)))
            else:
                vals.append(float(np.sum(res(np.zeros(0)) ** 2)))
        vals = np.array(vals)
        dchi = vals - min(chi2_min, vals.min())
        inside = dchi <= CHI2_95
        lo_open, hi_open = bool(inside[0]), bool(inside[-1])
        lo = _crossing(grid, dchi, side=-1, u0=fit.u[j])
        hi = _crossing(grid, dchi, side=+1, u0=fit.u[j])
        status = ("not identifiable" if lo_open and hi_open else
                  "bounded on one side" if lo_open or hi_open else "identifiable")
        out.append(Profile(model.space.free[j], grid, dchi, (lo, hi), status))
    return out


def _crossing(grid, dchi, side, u0):
    """Where the profile crosses the 95 % level on one side of the optimum (box end if never)."""
    order = np.argsort(grid)
    g, d = grid[order], dchi[order]
    k0 = int(np.argmin(np.abs(g - u0)))
    rng = range(k0, len(g) - 1) if side > 0 else range(k0, 0, -1)
    for k in rng:
        k2 = k + side
        if d[k2] > CHI2_95 >= d[k]:
            a = (CHI2_95 - d[k]) / (d[k2] - d[k])
            return float(g[k] + a * (g[k2] - g[k]))
    return float(g[-1] if side > 0 else g[0])


def correlated_pairs(correlation, names, threshold: float = 0.95) -> list:
    """Pairs of free parameters whose Laplace correlation reaches ``threshold`` in
    magnitude, strongest first: the data determine a combination of the two better than
    either (nu and beta on compression relaxation: both set the fibres' relaxation rate),
    and along that ridge the linear (Laplace) interval can be too short; the profile
    interval is the one to read there."""
    C = np.nan_to_num(np.asarray(correlation, float))
    if C.shape != (len(names), len(names)):
        raise ValueError(f"correlation is {C.shape}, expected {len(names)} x {len(names)}")
    out = [{"a": names[i], "b": names[j], "r": float(C[i, j])}
           for i in range(len(names)) for j in range(i + 1, len(names)) if abs(C[i, j]) >= threshold]
    return sorted(out, key=lambda p: -abs(p["r"]))


@dataclasses.dataclass(frozen=True)
class SpecimenSpread:
    cov_u: np.ndarray             # unit coordinates
    sd_u: np.ndarray
    n_specimens: int              # the fewest specimens of any target
    t95: float                    # two-sided 95 % Student t quantile with n_specimens - 1 degrees of freedom


def specimen_spread(fit, objective, targets, min_specimens: int = 3) -> SpecimenSpread | None:
    """Covariance of the optimum under resampling of the specimens whose mean curves were
    fitted: with d_k the weighted deviation of specimen k's curves from the mean curve in
    the residual layout (each target's block divided by sqrt(n_j (n_j - 1)), n_j its
    specimens) and g_k = (J^T J)^+ J^T d_k, Cov = sum_k g_k g_k^T; for a model linear in
    the parameters it equals the variance of the per-specimen estimates divided by n.
    Specimens are matched across targets by label (the same specimen in two protocols
    deviates alike). None where a target has fewer than ``min_specimens`` specimen curves."""
    if any(t.force_specimens is None or len(t.specimen_labels) < min_specimens for t in targets):
        return None
    labels = list(dict.fromkeys(lab for t in targets for lab in t.specimen_labels))
    rows = np.zeros((len(labels), fit.residuals.size))
    a = 0
    for t in targets:
        n = len(t.specimen_labels)
        mean = {"force": t.force, "volume_zp": t.volume_zp, "volume_op": t.volume_op}
        width = sum(b.size for b in objective.residual_blocks(t, mean).values())
        for k, lab in enumerate(t.specimen_labels):
            curves = {"force": t.force_specimens[k], "volume_op": t.volume_op,
                      "volume_zp": t.volume_zp if t.volume_zp_specimens is None else t.volume_zp_specimens[k]}
            curves = {q: np.where(np.isfinite(v), v, mean[q]) for q, v in curves.items()}   # no value: no deviation
            d = np.concatenate(list(objective.residual_blocks(t, curves).values()))
            rows[labels.index(lab), a:a + width] = d / np.sqrt(n * (n - 1))
        a += width
    if a != fit.residuals.size:
        raise ValueError(f"specimen_spread: residual layout of {a} rows, the fit has {fit.residuals.size}")
    J = np.asarray(fit.jacobian, float)
    G = np.linalg.pinv(J.T @ J) @ J.T @ rows.T
    cov = G @ G.T
    n_min = min(len(t.specimen_labels) for t in targets)
    return SpecimenSpread(cov, np.sqrt(np.clip(np.diag(cov), 0, None)), n_min, float(stats.t.ppf(0.975, n_min - 1)))
