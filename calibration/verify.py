"""The full model has the last word: FOM at the surrogate optimum, and refinement.

The FOM is run at the optimum; the table reports FOM-vs-data R^2 and the surrogate-vs-FOM
gap. When the gap exceeds the tolerance, a few FOM-in-the-loop iterations of output
space mapping follow: the surrogate is corrected by the current FOM-minus-surrogate
difference (a fixed curve), the corrected surrogate is re-optimised from the current
point, the FOM is run there, and the loop stops when the gap is within tolerance or the
FOM fit stops improving. Every step is reported.

Output space mapping with a fixed (zero-order) correction stops where the corrected
surrogate's gradient vanishes, which is not the FOM's optimum when the surrogate's slope
is off along a weakly determined direction (a correlated pair such as nu and beta moves
far for a small change of the curves). :func:`polish` (experimental, off by default) then
takes steps on the FOM itself, from the first-order corrected surrogate (Gauss-Newton
without one), with a forward-difference FOM Jacobian in the unit box (one FOM run per
free parameter and target), bounded to the box, each kept only if it lowers the likelihood's
chi^2 (the weights the Laplace approximation uses, re-estimated from the FOM residuals
before each step); its last Jacobian and residuals are the FOM's own Laplace
approximation at the final point. Minimising Eq. 16 instead would weigh the few image
volumes, whose pixelisation makes them step functions of the parameters, like hundreds
of force samples, while the uncertainty counts them at their measurement floor: the
estimate and its interval would describe different criteria.
"""
from __future__ import annotations

import dataclasses
import logging

import numpy as np
from scipy.optimize import least_squares, lsq_linear

from oomech.calibration import objective as objective_mod
from oomech.calibration import uncertainty
from oomech.calibration.search import least_squares_from

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Verification:
    u: np.ndarray
    values: dict
    fom_pred: list
    surrogate_pred: list
    quality_fom: dict             # objective.fit_quality(FOM vs data)
    quality_surrogate: dict
    gap: dict                     # tag -> {force_max_error, volume_zp_max_error_pp} surrogate vs FOM
    objective_fom: float
    refined: bool
    iterations: tuple             # per refinement iteration: dict of numbers
    polish: tuple = ()            # per step on the FOM's chi^2 (verify.polish): dict of numbers
    fom_residuals: np.ndarray | None = None   # FOM residuals and Jacobian (unit coordinates) at
    fom_jacobian: np.ndarray | None = None    # the final point, when polished


def gap_of(fom_pred, sur_pred, targets) -> dict:
    out = {}
    for t, f, s in zip(targets, fom_pred, sur_pred):
        F, S = np.asarray(f["force"]).ravel(), np.asarray(s["force"]).ravel()
        ok = np.isfinite(F)
        out[t.tag] = {"force_max_error": float(np.max(np.abs(F[ok] - S[ok])) / np.max(np.abs(F[ok]))),
                      "volume_zp_max_error_pp": float(100 * np.nanmax(np.abs(np.asarray(f["volume_zp"]) - np.asarray(s["volume_zp"]))))}
    return out


def _first(pred):
    return [{q: np.asarray(v)[0] for q, v in p.items()} for p in pred]


def verify(fit, sur_model, fom_model, objective, tol_force: float = 0.01, tol_volume_pp: float = 0.3,
           max_refine: int = 3, polish_steps: int = 0) -> Verification:
    targets = sur_model.targets
    u = fit.u.copy()
    fom = _first(fom_model.predict(u[None, :]))
    sur = _first(sur_model.predict(u[None, :]))
    g = gap_of(fom, sur, targets)
    obj_fom = objective.value(targets, fom)
    iters = [{"iteration": 0, "objective_fom": obj_fom, **{f"{k}.{m}": v for k, d in g.items() for m, v in d.items()}}]
    refined = False

    def within(gap):
        return all(d["force_max_error"] <= tol_force and d["volume_zp_max_error_pp"] <= tol_volume_pp for d in gap.values())

    best = (obj_fom, u, fom, sur)
    for it in range(1, max_refine + 1):
        if within(g):
            break
        refined = True
        corr = [{q: np.asarray(f[q]) - np.asarray(s[q]) for q in f} for f, s in zip(fom, sur)]
        corrected = _Corrected(sur_model, corr)
        r = least_squares_from(corrected, objective, u)
        u_new = r.x.copy()
        fom_new = _first(fom_model.predict(u_new[None, :]))
        sur_new = _first(sur_model.predict(u_new[None, :]))
        obj_new = objective.value(targets, fom_new)
        g = gap_of(fom_new, sur_new, targets)
        iters.append({"iteration": it, "objective_fom": obj_new,
                      **{f"{k}.{m}": v for k, d in g.items() for m, v in d.items()}})
        log.info("FOM-in-the-loop refinement %d: FOM objective %.4g -> %.4g", it, best[0], obj_new)
        if obj_new < best[0]:
            best = (obj_new, u_new, fom_new, sur_new)
            u, fom, sur = u_new, fom_new, sur_new
        else:
            break
    obj_fom, u, fom, sur = best
    steps, r_f, J_f = (), None, None
    if polish_steps > 0:
        u, fom, obj_fom, steps, r_f, J_f = polish(fom_model, objective, u, fom, polish_steps, surrogate=sur_model)
        sur = _first(sur_model.predict(u[None, :]))
    return Verification(u, sur_model.space.values(u), fom, sur, objective_mod.fit_quality(targets, fom),
                        objective_mod.fit_quality(targets, sur), gap_of(fom, sur, targets), obj_fom, refined,
                        tuple(iters), steps, r_f, J_f)


def polish(fom_model, objective, u, fom, steps: int = 3, h: float = 0.005, radius: float = 0.2,
           trials: int = 4, chi2_tol: float = 0.1, surrogate=None):
    """Trust-region steps on the FOM from ``u`` (unit coordinates; ``fom`` its predictions)
    on the likelihood's chi^2, sum(Lambda r^2), with the weights of :func:`uncertainty.noise_model`
    re-estimated from the FOM residuals before each step (feasible generalised least
    squares), so the point estimate and its Laplace uncertainty describe the same criterion.

    All runs march on the step times the adaptive control chose at ``u``
    (``fom_model.frozen_steps``, where the model has it): with adaptive steps the
    responses jump when a parameter changes a little, which breaks finite differences.
    Each step takes J_f, the FOM residuals' Jacobian, by forward differences of step ``h``
    (backward at the upper bound) with exact FE volumes (image volumes are step functions of
    the parameters); the residuals themselves are those of ``fom_model`` (volumes as
    measured). The step minimises chi^2 of a model inside the box |v - u|_inf <= Delta
    (and the unit box): without ``surrogate`` the linear one, r + J_f (v - u) (Gauss-Newton);
    with it the first-order corrected surrogate, r_s(v) + (r_f - r_s)(u) + (J_f - J_s)(v - u),
    which matches the FOM's residuals and Jacobian at u and keeps the surrogate's
    curvature, so it can follow a curved valley (trust-region model management, the
    first-order output space mapping: its fixed points are the FOM's stationary points).
    The trial is kept if the FOM's chi^2 falls; Delta (first ``radius``) shrinks to a
    quarter of the step when the FOM's decrease is below a quarter of the model's (up to
    ``trials`` trials per Jacobian) and doubles when it is above three quarters at the
    boundary. The loop stops when chi^2 falls by less than ``chi2_tol``. Returns
    (u, fom, Eq. 16 objective, per-step records, residuals, Jacobian at the last
    linearisation)."""
    u = np.array(u, float)
    if hasattr(fom_model, "frozen_steps"):
        fom_model = fom_model.frozen_steps(u)
        fom = _first(fom_model.predict(u[None, :]))
    targets = fom_model.targets
    smooth = fom_model.with_exact_volumes()
    r = objective.residuals(targets, fom)
    records, J, delta = [], None, float(radius)
    for k in range(steps):
        lam = uncertainty.noise_model(r, objective, targets).row_weights
        sq = np.sqrt(lam)
        chi2 = float(np.sum(lam * r ** 2))
        hs = np.where(u + h <= 1.0, h, -h)
        U = np.vstack([u[None, :], u[None, :] + np.diag(hs)])
        pred = smooth.predict(U)
        r0 = objective.residuals(targets, _first_at(pred, 0))
        J = np.column_stack([(objective.residuals(targets, _first_at(pred, i + 1)) - r0) / hs[i]
                             for i in range(u.size)])
        ok = np.isfinite(r) & np.all(np.isfinite(J), axis=1)
        if surrogate is None:
            def model(v):
                return sq[ok] * (r[ok] + J[ok] @ (v - u))

            def argmin(lo, hi):
                return u + lsq_linear(sq[ok, None] * J[ok], -sq[ok] * r[ok], bounds=(lo - u, hi - u)).x
        else:
            def rs(v):
                return objective.residuals(targets, surrogate.predict(np.atleast_2d(v)))[0]
            rs0 = rs(u)
            Js = np.column_stack([(rs(u + hs[i] * np.eye(u.size)[i]) - rs0) / hs[i] for i in range(u.size)])
            off, D = (r - rs0)[ok], (J - Js)[ok]

            def model(v):
                return sq[ok] * (rs(v)[ok] + off + D @ (v - u))

            def argmin(lo, hi):
                return least_squares(model, np.clip(u, lo, hi), bounds=(lo, hi), method="trf", diff_step=1e-4,
                                     xtol=1e-10, ftol=1e-12, gtol=1e-10, max_nfev=200).x
        rec = {"step": k + 1, "chi2_before": chi2, "objective_before": objective.value(targets, fom),
               "accepted": False, "step_norm": 0.0, "trials": 0,
               "model": "gauss-newton" if surrogate is None else "corrected surrogate"}
        m0 = float(np.sum(model(u) ** 2))
        for _ in range(trials):
            lo, hi = np.maximum(-1.0, u - delta), np.minimum(1.0, u + delta)
            v = argmin(lo, hi)
            predicted = m0 - float(np.sum(model(v) ** 2))
            if not predicted > 1e-9 * max(chi2, 1.0):
                rec["stationary"] = True          # the model sees no decrease: a stationary point
                break
            rec["trials"] += 1
            fom_t = _first(fom_model.predict(v[None, :]))
            r_t = objective.residuals(targets, fom_t)
            chi2_t = float(np.sum(lam * r_t ** 2))
            rho = (chi2 - chi2_t) / predicted if np.isfinite(chi2_t) else -np.inf
            size = float(np.max(np.abs(v - u)))
            if rho < 0.25:
                delta = 0.25 * size
            elif rho > 0.75 and size >= 0.99 * delta:
                delta = 2.0 * delta
            if rho > 0.0:
                rec.update(accepted=True, chi2_after=chi2_t, objective_after=objective.value(targets, fom_t),
                           step_norm=float(np.linalg.norm(v - u)), ratio=float(rho))
                u, fom, r = v, fom_t, r_t
                break
        rec["radius"] = delta
        records.append(rec)
        log.info("step %d on the FOM (%s): chi2 %.6g -> %s (%d trials, radius %.3g)", k + 1, rec["model"], chi2,
                 f"{rec['chi2_after']:.6g}" if rec["accepted"] else "no decrease, kept the point",
                 rec["trials"], delta)
        if not rec["accepted"] or chi2 - rec["chi2_after"] < chi2_tol:
            break
    return u, fom, objective.value(targets, fom), tuple(records), r, J


def _first_at(pred, i):
    return [{q: np.asarray(v)[i] for q, v in p.items()} for p in pred]


class _Corrected:
    """The surrogate plus a fixed correction curve (output space mapping)."""

    def __init__(self, model, corr):
        self.m, self.corr = model, corr
        self.targets, self.space = model.targets, model.space
        self.n_evals = 0

    def predict(self, U):
        out = self.m.predict(U)
        self.n_evals += np.atleast_2d(U).shape[0]
        return [{q: v + np.nan_to_num(c.get(q, 0.0))[None, :] if q in c else v for q, v in p.items()}
                for p, c in zip(out, self.corr)]
