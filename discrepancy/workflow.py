"""The discrepancy workflow: calibrate the baseline, predict every protocol, localise the
disagreement, name the missing effect (or answer "none needed" / "unexplained"), add it,
and show the gap before and after on the FOM.

Every model evaluation here is a full-model run at the data's mean geometry (coarse mesh
by default); the baseline may be calibrated on a surrogate first (``surrogate=``) or by
FOM least squares over a few parameters.
"""
from __future__ import annotations

import dataclasses
import logging
import time

import numpy as np
from scipy.optimize import least_squares

from oomech.calibration import models as calibration_models
from oomech.calibration import objective, workflow
from oomech.calibration.uncertainty import lag1
from oomech.discrepancy import candidates as cand_mod
from oomech.discrepancy import localise as loc_mod
from oomech.discrepancy import naming
from oomech.errors import InputError
from oomech.fom import protocol as protocol_mod
from oomech.fom.parameters import Parameters
from oomech.workers import Workers

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Settings:
    free: tuple = ("c0", "k_ref")           # baseline parameters refitted with each candidate
    mesh: str = "coarse"
    step: float = 0.05                       # log step of the baseline derivatives
    calibration: str | None = None           # tag of the calibration protocol (default: first)
    library: tuple = cand_mod.LIBRARY
    start: tuple = ()                        # (name, SI value) start / held values of the baseline
    noise_factor: float = 2.0                # baseline adequate if force RMS <= this x the noise estimate
    volume_tol_pp: float = 1.0               # ... and ZP volume RMS <= this (imaging error)
    max_fom_fit: int = 40                    # FOM runs of the baseline least squares (no surrogate)
    # its stopping rule: an accepted step that lowers the cost by less than fit_ftol (relative),
    # or changes the log parameters by less than fit_xtol (relative to their norm, scipy's
    # rule). Parameter sets 0.5 % apart near the optimum give costs up to 4 % apart (the
    # FOM's adaptive steps), so smaller changes are not resolved; and the naming refits the
    # free parameters' shifts beside every candidate, so it does not need them resolved.
    fit_ftol: float = 1e-2
    fit_xtol: float = 1e-3
    workers: int = 2                         # processes for independent FOM runs
    imaging: bool = True                     # FOM volumes measured like image data (see fom_run)
    refine: int = 3                          # chord refinements of each candidate's signature (at most)
    solver: tuple = ()                       # FOM solver table of every run (pairs; empty: the defaults)


@dataclasses.dataclass(frozen=True)
class DiscrepancyResult:
    answer: str
    reason: str
    baseline: dict                           # calibrated baseline values
    localisation: dict
    scores: list                             # naming.Score, best first
    baseline_score: naming.Score
    gap: list                                # rows: protocol, quantity, before, after
    added: dict                              # parameters after the addition ({} if none)
    fom_runs: int
    seconds: float


def protocol_of(t):
    return protocol_mod.named(t.protocol, t.D)


def fom_run(t, values, mesh, imaging: bool = True, solver=None) -> dict:
    """One FOM run at the target's geometry (:func:`oomech.calibration.models.fom_run`):
    force and ZP volume at the target's times (NaN beyond what converged) and the run's
    status. ``imaging``: where the data's volumes come from images (the target's
    ``pixel_um``), the run's are measured the same way, so the imaging's systematic error
    is shared by model and data instead of read as an effect. ``solver``: the FOM's
    solver table (``simulate(..., solver=...)``)."""
    ds, d = calibration_models.fom_run(values, t, mesh, imaging, dict(solver or {}), None)
    return {"force": d["force"], "volume_zp": d["volume_zp"], "status": ds.attrs["status"]}


class FOM:
    """FOM predictions at the targets' times, counted; batches run on ``workers``
    processes (:class:`oomech.workers.Workers`: started at the first parallel batch and
    kept for the later ones, until :meth:`close` or the end of a ``with`` block)."""

    def __init__(self, mesh, progress=None, workers: int = 1, imaging: bool = True, solver=None):
        self.mesh, self.runs, self.progress, self.workers, self.imaging = mesh, 0, progress, workers, imaging
        self.solver = dict(solver or {})
        self._pool = Workers(workers)

    def __call__(self, t, values) -> dict:
        return self.batch([(t, values)])[0]

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        self._pool.close()

    def batch(self, jobs) -> list:
        n = len(jobs)
        out = self._pool.map(fom_run, [t for t, _ in jobs], [v for _, v in jobs], [self.mesh] * n,
                             [self.imaging] * n, [self.solver] * n)
        for (t, _), _o in zip(jobs, out):
            self.runs += 1
            if self.progress:
                self.progress(self.runs, t.tag)
        return out


def _blocks(targets, preds):
    """Weighted residual vector (data - model) and the protocol of each row."""
    r, prot, sizes = [], [], []
    for t, p in zip(targets, preds):
        for q, data in (("force", t.force), ("volume_zp", t.volume_zp)):
            m = np.nan_to_num(np.asarray(p[q], float), nan=0.0)
            ok = np.isfinite(data)
            if not ok.any():                  # a quantity the data do not hold (no image file)
                continue
            w = 1.0 / (np.sqrt(ok.sum()) * np.max(np.abs(data[ok])))
            r.append(w * (data[ok] - m[ok]))
            prot += [t.tag] * int(ok.sum())
            sizes.append(int(ok.sum()))
    return np.concatenate(r), np.array(prot), sizes


def _diff(targets, a, b):
    """Weighted model difference a - b in the residual layout."""
    out = []
    for t, pa, pb in zip(targets, a, b):
        for q, data in (("force", t.force), ("volume_zp", t.volume_zp)):
            ok = np.isfinite(data)
            if not ok.any():
                continue
            w = 1.0 / (np.sqrt(ok.sum()) * np.max(np.abs(data[ok])))
            out.append(w * (np.nan_to_num(np.asarray(pa[q])[ok]) - np.nan_to_num(np.asarray(pb[q])[ok])))
    return np.concatenate(out)


def _neff_weights(r, sizes):
    w, a = [], 0
    for n in sizes:
        rho = min(max(lag1(r[a:a + n]), 0.0), 0.999)
        w.append(np.full(n, (1 - rho) / (1 + rho)))
        a += n
    return np.concatenate(w)


def calibrate_baseline(targets, settings: Settings, fom: FOM, surrogate=None) -> dict:
    """Baseline values: surrogate calibration (FOM-verified) or FOM least squares."""
    cal = [t for t in targets if t.tag == (settings.calibration or targets[0].tag)]
    if not cal:
        raise InputError("calibration", f"no data for {settings.calibration!r}; have {', '.join(t.tag for t in targets)}")
    base = dict(settings.start)
    if surrogate is not None:
        res = workflow.run(surrogate, cal, verify="fom", mesh=settings.mesh, numerical=False,   # values only
                           solver=dict(settings.solver) or None)
        return dict(res.space.held) | res.values | base
    p0 = Parameters(base)
    v0 = np.array([p0[n] for n in settings.free], float)
    ob = objective.Objective()

    def vals(x):                    # x = ln(value / start), within a factor e^1.5 of the start
        return base | {n: float(v * np.exp(xi)) for n, v, xi in zip(settings.free, v0, x)}

    last = {}

    def res(x):
        last["x"], last["r"] = np.array(x, float), ob.residuals(cal, [fom(t, vals(x)) for t in cal])
        log.debug("baseline fit: log change %s, cost %.6g", np.round(last["x"], 6), 0.5 * float(last["r"] @ last["r"]))
        return last["r"]

    def jac(x):                     # forward differences, the perturbed runs in one parallel batch
        x = np.asarray(x, float)
        f0 = last["r"] if "x" in last and np.array_equal(last["x"], x) else res(x)
        h = 1e-3
        out = fom.batch([(t, vals(x + h * e)) for e in np.eye(x.size) for t in cal])
        n = len(cal)
        return np.column_stack([(ob.residuals(cal, out[i * n:(i + 1) * n]) - f0) / h for i in range(x.size)])
    sol = least_squares(res, np.zeros(v0.size), jac=jac, bounds=(-1.5, 1.5), x_scale=1.0,
                        max_nfev=max(2, settings.max_fom_fit // (v0.size + 1)), xtol=settings.fit_xtol,
                        ftol=settings.fit_ftol)
    return base | {n: float(v * np.exp(xi)) for n, v, xi in zip(settings.free, v0, sol.x)}


def _noise(t) -> float:
    return float(np.std(np.diff(t.force)) / np.sqrt(2.0))


def gap_table(targets, preds, window: int = 21) -> list:
    """Systematic gap per (protocol, quantity): RMS of the residual after a running mean
    over ``window`` force samples (2 s at 10 Hz), which removes the sensor noise but keeps
    any systematic misfit; relative to the maximum force. Volumes (a few images): the RMS
    residual in percentage points. ``rms`` is the raw RMS of the force residual."""
    rows = []
    for t, p in zip(targets, preds):
        for q, data in (("force", t.force), ("volume_zp", t.volume_zp)):
            m = np.asarray(p[q])
            ok = np.isfinite(data) & np.isfinite(m)
            if q == "force":
                scale = np.max(np.abs(data[ok]))
                r = (m[ok] - data[ok]) / scale
                w = min(window, r.size)
                smooth = np.convolve(r, np.ones(w) / w, mode="valid")
                rows.append({"protocol": t.tag, "quantity": q, "gap": float(np.sqrt(np.mean(smooth ** 2))),
                             "rms": float(np.sqrt(np.mean(r ** 2)))})
            else:
                r = (m[ok] - data[ok]) / 0.01
                rows.append({"protocol": t.tag, "quantity": q, "gap": float(np.sqrt(np.mean(r ** 2))),
                             "rms": float(np.sqrt(np.mean(r ** 2)))})
    return rows


def run(targets, settings: Settings = Settings(), surrogate=None, progress=None) -> DiscrepancyResult:
    with FOM(settings.mesh, progress, settings.workers, settings.imaging, settings.solver) as fom:
        return _run(targets, settings, surrogate, fom, time.perf_counter())


def _run(targets, settings, surrogate, fom, t0) -> DiscrepancyResult:
    theta = calibrate_baseline(targets, settings, fom, surrogate)
    log.info("baseline: %s", theta)
    # every run the naming needs, in one batch: baseline, derivatives, signatures
    sets = [theta] + [theta | {n: cand_mod.value_of(theta, n) * np.exp(settings.step)} for n in settings.free] \
        + [c.apply(theta, 1.0) for c in settings.library]
    flat = fom.batch([(t, v) for v in sets for t in targets])
    nt = len(targets)
    runs = [flat[i * nt:(i + 1) * nt] for i in range(len(sets))]
    base = runs[0]
    prots = [protocol_of(t) for t in targets]
    loc = loc_mod.localise(targets, base, prots)
    r, rows_prot, sizes = _blocks(targets, base)
    # baseline parameter derivatives (log) and candidate signatures, all by the FOM
    J = [_diff(targets, runs[1 + i], base) / settings.step for i in range(len(settings.free))]
    J = np.column_stack(J) if J else np.zeros((r.size, 0))
    wn = _neff_weights(r, sizes)
    b_score = naming.score("baseline", r, J, None, rows_prot, wn)
    scores, sigs = [], {}
    for j, c in enumerate(settings.library):
        S = _diff(targets, runs[1 + len(settings.free) + j], base)
        sigs[c.name] = S
        scores.append(naming.score(c.name, r, J, S, rows_prot, wn, c.bounds))
        log.info("candidate %s: strength %.3g, IC %.1f (baseline %.1f)", c.name, scores[-1].strength, scores[-1].ic, b_score.ic)
    # chord refinement: the effects are nonlinear in their strength, so each candidate's
    # signature is replaced by the chord to the FOM run at its fitted point (baseline
    # shift and strength), and the fit repeated; at that point the model is then exact
    # (candidates the linear fit finds some use for: non-zero strength, IC below the baseline's;
    # until the strengths settle to 2 %)
    todo = [j for j, sc in enumerate(scores) if abs(sc.strength) > 1e-3 and sc.ic < b_score.ic]
    for _ in range(settings.refine):
        if not todo:
            break
        points = [settings.library[j].apply(_shifted(theta, settings.free, scores[j].delta), scores[j].strength)
                  for j in todo]
        flat = fom.batch([(t, v) for v in points for t in targets])
        scores_before = {j: scores[j].strength for j in todo}
        for k, j in enumerate(todo):
            c, sc = settings.library[j], scores[j]
            S = (_diff(targets, flat[k * nt:(k + 1) * nt], base) - J @ sc.delta) / sc.strength
            sigs[c.name] = S
            scores[j] = naming.score(c.name, r, J, S, rows_prot, wn, c.bounds)
            log.info("candidate %s refined: strength %.3g, IC %.1f", c.name, scores[j].strength, scores[j].ic)
        todo = [j for j, old in scores_before.items()
                if abs(scores[j].strength - old) > 0.02 * abs(old) and abs(scores[j].strength) > 1e-3]
    before = gap_table(targets, base)
    force_ok = all(row["rms"] * np.max(np.abs(t.force)) <= settings.noise_factor * _noise(t)
                   for t in targets for row in before if row["protocol"] == t.tag and row["quantity"] == "force")
    vol_ok = all(row["rms"] <= settings.volume_tol_pp for row in before if row["quantity"] == "volume_zp")
    dec = naming.decide(b_score, scores, adequate=force_ok and vol_ok)
    gap, added = [{"protocol": b["protocol"], "quantity": b["quantity"], "before": b["gap"], "after": b["gap"]}
                  for b in before], {}
    if dec.answer not in ("none needed", "unexplained"):
        c = next(c for c in settings.library if c.name == dec.answer)
        s = next(s for s in scores if s.name == c.name)
        added = c.apply(_shifted(theta, settings.free, s.delta), s.strength)
        after = gap_table(targets, fom.batch([(t, added) for t in targets]))
        gap = [{"protocol": b["protocol"], "quantity": b["quantity"], "before": b["gap"], "after": a["gap"]}
               for b, a in zip(before, after)]
    cal = settings.calibration or targets[0].tag
    for g in gap:
        g["held_out"] = g["protocol"] != cal
    return DiscrepancyResult(dec.answer, dec.reason, theta, loc, dec.scores, b_score, gap, added, fom.runs,
                             time.perf_counter() - t0)


def _shifted(theta: dict, free, delta) -> dict:
    """theta with the free parameters scaled by exp(delta) (log changes)."""
    return theta | {n: cand_mod.value_of(theta, n) * float(np.exp(d)) for n, d in zip(free, delta)}
