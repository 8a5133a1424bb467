"""The full model has the last word: FOM at the surrogate optimum, and refinement.

The FOM is run at the optimum; the table reports FOM-vs-data R^2 and the surrogate-vs-FOM
gap. When the gap exceeds the tolerance, a few FOM-in-the-loop iterations of output
space mapping follow: the surrogate is corrected by the current FOM-minus-surrogate
difference (a fixed curve), the corrected surrogate is re-optimised from the current
point, the FOM is run there, and the loop stops when the gap is within tolerance or the
FOM fit stops improving. Every step is reported.
"""
from __future__ import annotations

import dataclasses
import logging

import numpy as np

from oomech.calibration import objective as objective_mod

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
           max_refine: int = 3) -> Verification:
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
        from oomech.calibration.search import least_squares_from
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
    return Verification(u, sur_model.space.values(u), fom, sur, objective_mod.fit_quality(targets, fom),
                        objective_mod.fit_quality(targets, sur), gap_of(fom, sur, targets), obj_fom, refined, tuple(iters))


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
