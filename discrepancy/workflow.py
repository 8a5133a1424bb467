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
from oomech.discrepancy import candidates as cand_mod
from oomech.discrepancy import experiments, naming
from oomech.discrepancy import localise as loc_mod
from oomech.errors import InputError
from oomech.fom import protocol as protocol_mod
from oomech.fom.solver_table import solver_settings
from oomech.workers import Workers

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Settings:
    #: baseline parameters refitted with each candidate; may include the geometry scales of
    #: candidates.GEOMETRY_SCALES (t_zp_scale, D_scale: the stated geometry's systematic error)
    free: tuple = ("c0", "k_ref")
    mesh: str = "coarse"
    step: float = 0.05                       # log step of the baseline derivatives
    calibration: str | None = None           # tag of the calibration protocol (default: first)
    library: tuple = cand_mod.LIBRARY
    #: the stated geometry's errors, weighed beside the library (candidates.NUISANCES); one
    #: whose parameter is refitted with the baseline (``free``) is left out
    nuisances: tuple = cand_mod.NUISANCES
    start: tuple = ()                        # (name, SI value) start / held values of the baseline
    alpha: float = 0.01                      # false-alarm rate of "an effect is missing" (naming.decide)
    min_gap_ic: float = 6.0                  # IC margin below which two candidates are "ambiguous"
    propose: bool = True                     # rank the menu's experiments when the answer is ambiguous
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
    refine: int = 3                          # chord refinements of each candidate's fit (at most)
    screen_p: float = 0.2                    # ... of those whose linear fit's LR tail is below this
    solver: tuple = ()                       # FOM solver table of every run (pairs; empty: the defaults)
    #: failed steps a FOM run may take before it stops (Stepping.max_failures; None: no
    #: limit), unless ``solver`` sets it. The candidates' fits try values far from the data
    #: (zona damage at its bound), where a run can fail at a softening step dozens of times
    #: before it gives up; what it returns, a curve that ends seconds into the protocol, is
    #: the same in kind either way.
    max_failures: int | None = 8
    #: Newton iterations a step may take before it is cut and retried at half the step, as a
    #: failed one is (oomech.tolerances' newton_maxiter, 25; None: that), unless ``solver``
    #: sets it. At the FOM's defaults no converged step of the four protocols takes more
    #: than 11 (coarse mesh, Table 1); on the fast integration (solver_table.FAST: steps of
    #: delta 0.02) a few take 13-22 and are then taken in two. The iterations past 12 are
    #: mostly spent by the fits far from the data (zona damage at its bound) on steps that
    #: fail anyway (benchmarks/studies/newton_cap/).
    newton_maxiter: int | None = 12


def solver_table(settings: Settings) -> dict | None:
    """The solver table of the workflow's FOM runs: ``settings.solver`` with its
    ``max_failures`` and ``newton_maxiter`` (None where none sets anything)."""
    table = dict(settings.solver)
    for key in ("max_failures", "newton_maxiter"):
        if getattr(settings, key) is not None:
            table.setdefault(key, getattr(settings, key))
    return table or None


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
    evidence: dict = dataclasses.field(default_factory=dict)   # naming.Decision.evidence
    alternatives: list = dataclasses.field(default_factory=list)  # per named candidate: values, gap after
    proposal: dict | None = None             # experiments.propose, where the answer is ambiguous
    #: per candidate and shape node, the strength these data would flag (:func:`detection`)
    detection: list = dataclasses.field(default_factory=list)


def candidates_of(settings: Settings) -> tuple:
    """The candidates the naming weighs: the library, then the nuisances whose parameter
    the baseline does not refit."""
    return tuple(settings.library) + tuple(c for c in settings.nuisances if c.parameter not in settings.free)


def protocol_of(t):
    return protocol_mod.named(t.protocol, t.D)


def fom_run(t, values, mesh, imaging: bool = True, solver=None) -> dict:
    """One FOM run at the target's geometry (:func:`oomech.calibration.models.fom_run`):
    force and ZP volume at the target's times (NaN beyond what converged) and the run's
    status. ``imaging``: where the data's volumes come from images (the target's
    ``pixel_um``), the run's are measured the same way, so the imaging's systematic error
    is shared by model and data instead of read as an effect. ``solver``: the FOM's
    solver table (``simulate(..., solver=...)``)."""
    values = dict(values)
    scales = {k: float(values.pop(k)) for k in cand_mod.GEOMETRY_SCALES if k in values}
    if scales:                 # nuisance factors on the stated geometry (candidates.GEOMETRY_SCALES)
        t = dataclasses.replace(t, D=t.D * scales.get("D_scale", 1.0), t_zp=t.t_zp * scales.get("t_zp_scale", 1.0))
    ds, d = calibration_models.fom_run(values, t, mesh, imaging, dict(solver or {}), None)
    return {"force": d["force"], "volume_zp": d["volume_zp"], "status": ds.attrs["status"]}


class FOM:
    """FOM predictions at the targets' times, counted; batches run on ``workers``
    processes (:class:`oomech.workers.Workers`: started at the first parallel batch and
    kept for the later ones, until :meth:`close` or the end of a ``with`` block)."""

    def __init__(self, mesh, progress=None, workers: int = 1, imaging: bool = True, solver=None):
        self.mesh, self.runs, self.progress, self.workers, self.imaging = mesh, 0, progress, workers, imaging
        self.solver = dict(solver or {})
        solver_settings(self.solver)                # checked now, not in a worker at the first run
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
    """Weighted residual vector (data - model), the protocol of each row, the row count
    and quantity of each block, and each row's expected squared noise (force rows: the
    target's noise estimate; NaN for volumes, whose imaging error is not white)."""
    r, prot, sizes, kinds, noise = [], [], [], [], []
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
            kinds.append(q)
            noise.append(np.full(int(ok.sum()), (w * _noise(t)) ** 2 if q == "force" else np.nan))
    return np.concatenate(r), np.array(prot), sizes, kinds, np.concatenate(noise)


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


def calibrate_baseline(targets, settings: Settings, fom: FOM, surrogate=None) -> dict:
    """Baseline values: surrogate calibration (FOM-verified) or FOM least squares."""
    cal = [t for t in targets if t.tag == (settings.calibration or targets[0].tag)]
    if not cal:
        have = ", ".join(t.tag for t in targets)
        raise InputError("calibration", f"no data for {settings.calibration!r}; have {have}")
    base = dict(settings.start)
    if surrogate is not None:
        res = workflow.run(surrogate, cal, verify="fom", mesh=settings.mesh, numerical=False,   # values only
                           solver=solver_table(settings))
        return dict(res.space.held) | res.values | base
    v0 = np.array([cand_mod.value_of(base, n) for n in settings.free], float)
    # log bounds: a factor e^1.5 for the parameters, the stated relative bound for geometry scales
    rel = [cand_mod.GEOMETRY_SCALES.get(n) for n in settings.free]
    lo = np.array([-1.5 if r is None else np.log1p(-r) for r in rel])
    hi = np.array([1.5 if r is None else np.log1p(r) for r in rel])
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
    sol = least_squares(res, np.zeros(v0.size), jac=jac, bounds=(lo, hi), x_scale=1.0,
                        max_nfev=max(2, settings.max_fom_fit // (v0.size + 1)), xtol=settings.fit_xtol,
                        ftol=settings.fit_ftol)
    return base | {n: float(v * np.exp(xi)) for n, v, xi in zip(settings.free, v0, sol.x)}


def noise_sd(force) -> float:
    """The sensor noise's standard deviation in a force curve sampled at a fixed rate: the
    median absolute deviation of its second differences (1.4826 MAD / sqrt(6) for white
    noise), which the smooth response (ramps, relaxation) hardly enters and the few
    kinks of the protocol do not move; first differences would count a ramp's slope
    changes as noise."""
    d2 = np.diff(np.asarray(force, float)[np.isfinite(force)], 2)
    if d2.size < 3:
        return 0.0
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / np.sqrt(6.0))


def _noise(t) -> float:
    return noise_sd(t.force)


def gap_table(targets, preds, window: int = 21) -> list:
    """Systematic gap per (protocol, quantity). Force: the RMS of the residual after a
    running mean over ``window`` samples (2 s at 10 Hz; ``smoothed``), less the part the
    sensor noise leaves in such a mean (``noise_floor`` = sigma / sqrt(window), sigma from
    :func:`noise_sd`) in quadrature, relative to the maximum force; ``rms`` is the raw RMS
    of the residual. Volumes (a few images): the RMS residual in percentage points."""
    rows = []
    for t, p in zip(targets, preds):
        for q, data in (("force", t.force), ("volume_zp", t.volume_zp)):
            m = np.asarray(p[q])
            ok = np.isfinite(data) & np.isfinite(m)
            if q == "force":
                scale = np.max(np.abs(data[ok]))
                r = (m[ok] - data[ok]) / scale
                w = min(window, r.size)
                smooth = float(np.sqrt(np.mean(np.convolve(r, np.ones(w) / w, mode="valid") ** 2)))
                floor = noise_sd(data[ok]) / (np.sqrt(w) * scale)
                gap = float(np.sqrt(max(smooth ** 2 - floor ** 2, 0.0)))
                rows.append({"protocol": t.tag, "quantity": q, "gap": gap, "smoothed": smooth, "noise_floor": float(floor), "rms": float(np.sqrt(np.mean(r ** 2)))})
            else:
                r = (m[ok] - data[ok]) / 0.01
                rows.append({"protocol": t.tag, "quantity": q, "gap": float(np.sqrt(np.mean(r ** 2))),
                             "rms": float(np.sqrt(np.mean(r ** 2)))})
    return rows


def run(targets, settings: Settings = Settings(), surrogate=None, progress=None) -> DiscrepancyResult:
    with FOM(settings.mesh, progress, settings.workers, settings.imaging, solver_table(settings)) as fom:
        return _run(targets, settings, surrogate, fom, time.perf_counter())


@dataclasses.dataclass(frozen=True)
class Linearisation:
    """The FOM's answer near the baseline theta: its curves (``base``, per target), the
    weighted derivatives by the free parameters' logs (``J``) and each candidate's
    signatures at strength 1 (``nodes``: per candidate [(log shape or None, signature)])."""
    theta: dict
    base: list
    J: np.ndarray
    nodes: tuple


def linearise(targets, theta, settings: Settings, fom: FOM) -> Linearisation:
    """Every run the naming needs, in one batch: the baseline, its derivatives and each
    candidate's signature at strength 1 at every node of its shape range."""
    lib = candidates_of(settings)
    nodes_of = [[None] if c.shape is None else list(c.shape.grid()) for c in lib]
    sets = [theta] + [theta | {n: cand_mod.value_of(theta, n) * np.exp(settings.step)} for n in settings.free] \
        + [c.apply(theta, 1.0, z) for c, zs in zip(lib, nodes_of) for z in zs]
    flat = fom.batch([(t, v) for v in sets for t in targets])
    nt = len(targets)
    runs = [flat[i * nt:(i + 1) * nt] for i in range(len(sets))]
    base = runs[0]
    J = [_diff(targets, runs[1 + i], base) / settings.step for i in range(len(settings.free))]
    J = np.column_stack(J) if J else np.zeros((_blocks(targets, base)[0].size, 0))
    k, nodes = 1 + len(settings.free), []
    for zs in nodes_of:
        nodes.append(tuple((None if z is None else float(np.log(z)), _diff(targets, runs[k + i], base))
                           for i, z in enumerate(zs)))
        k += len(zs)
    return Linearisation(dict(theta), base, J, tuple(nodes))


def fit_candidates(targets, lin: Linearisation, settings: Settings):
    """The baseline's and every candidate's linear fit to the data's residuals (no FOM
    runs). Returns (baseline fit, fits, residual layout)."""
    r, rows_prot, sizes, kinds, noise = _blocks(targets, lin.base)
    b_fit = naming.fit("baseline", r, lin.J, None, rows_prot)
    fits = []
    for c, nodes in zip(candidates_of(settings), lin.nodes):
        if c.shape is None:
            fits.append(naming.fit(c.name, r, lin.J, nodes[-1][1], rows_prot, c.bounds))
        else:
            fits.append(naming.fit_family(c.name, r, lin.J, list(nodes), rows_prot, c.bounds))
    return b_fit, fits, (sizes, kinds, noise)


def refine(targets, lin: Linearisation, settings: Settings, fom: FOM):
    """Chord refinement: the effects are nonlinear in their strength (and shape), so each
    candidate's signature at its fitted shape becomes the chord to the FOM run at its fitted
    point (baseline shift, strength, shape) and the fit is repeated; at that point the
    model is then exact. Candidates the linear fit finds some use for (non-zero strength,
    SSR below the baseline's, likelihood-ratio tail below ``settings.screen_p``), until
    strengths and shapes settle to 2 % (at most
    ``settings.refine`` rounds). Returns the refined linearisation (a copy) and its fits."""
    lib, nt = candidates_of(settings), len(targets)
    b_fit, fits, layout = fit_candidates(targets, lin, settings)
    # screened by the linear fit's own evidence: a candidate with no sign of use there
    # (likelihood-ratio tail above settings.screen_p) is not refined
    _, pre, _ = naming.weigh(b_fit, fits, layout[0], layout[2])
    todo = [j for j, f in enumerate(fits) if abs(f.strength) > 1e-3 and f.ssr < b_fit.ssr
            and pre[j].p < settings.screen_p]
    for _ in range(settings.refine):
        if not todo:
            break
        flat = fom.batch([(t, _point(lin.theta, settings.free, lib[j], fits[j])) for j in todo for t in targets])
        nodes = list(lin.nodes)
        for m, j in enumerate(todo):
            f = fits[j]
            S = (_diff(targets, flat[m * nt:(m + 1) * nt], lin.base) - lin.J @ f.delta) / f.strength
            kept = tuple(n for n in nodes[j] if f.shape is not None and abs(n[0] - f.shape) > 1e-9)
            nodes[j] = kept + ((f.shape, S),)
        lin = dataclasses.replace(lin, nodes=tuple(nodes))
        before = fits
        b_fit, fits, layout = fit_candidates(targets, lin, settings)
        for j in todo:
            log.info("candidate %s refined: strength %.3g, shape %s, SSR %.4g (baseline %.4g)", fits[j].name,
                     fits[j].strength, _shape_si(fits[j]), fits[j].ssr, b_fit.ssr)
        todo = [j for j in todo if abs(fits[j].strength) > 1e-3 and (
            abs(fits[j].strength - before[j].strength) > 0.02 * abs(before[j].strength)
            or (before[j].shape is not None and abs(fits[j].shape - before[j].shape) > 0.02))]
    return lin, (b_fit, fits, layout)


def name(targets, lin: Linearisation, settings: Settings, fitted=None):
    """The naming's decision for data ``targets`` on the linearisation ``lin`` (no FOM
    runs; ``fitted``: :func:`fit_candidates`' answer where already computed). Returns
    (naming.Decision, baseline score, evidence, fits)."""
    b_fit, fits, (sizes, kinds, noise) = fitted or fit_candidates(targets, lin, settings)
    b_score, scores, weights = naming.weigh(b_fit, fits, sizes, noise)
    white = naming.whiteness(b_fit.residual, sizes, kinds)
    dec = naming.decide(b_score, scores, white, alpha=settings.alpha, min_gap_ic=settings.min_gap_ic)
    return dec, b_score, dec.evidence | weights, fits


def _run(targets, settings, surrogate, fom, t0) -> DiscrepancyResult:
    theta = calibrate_baseline(targets, settings, fom, surrogate)
    log.info("baseline: %s", theta)
    lib, nt = candidates_of(settings), len(targets)
    lin0 = linearise(targets, theta, settings, fom)
    loc = loc_mod.localise(targets, lin0.base, [protocol_of(t) for t in targets])
    lin, fitted = refine(targets, lin0, settings, fom)
    dec, b_score, evidence, fits = name(targets, lin, settings, fitted)
    detect = detection(lin0, fitted, settings)
    before = gap_table(targets, lin.base)
    gap = [{"protocol": b["protocol"], "quantity": b["quantity"], "before": b["gap"], "after": b["gap"]}
           for b in before]
    added, alternatives, proposal, points = {}, [], None, {}
    if dec.named:
        points = {n: _point(theta, settings.free, lib[_index(lib, n)], fits[_index(lib, n)]) for n in dec.named}
        flat = fom.batch([(t, points[n]) for n in dec.named for t in targets])
        for m, n in enumerate(dec.named):
            after = gap_table(targets, flat[m * nt:(m + 1) * nt])
            f, c = fits[_index(lib, n)], lib[_index(lib, n)]
            alternatives.append({"name": n, "values": points[n], "strength": f.strength, "shape": _shape_si(f),
                                 "shape_parameter": c.shape.parameter if c.shape is not None else None,
                                 "gap": [{"protocol": b["protocol"], "quantity": b["quantity"], "before": b["gap"],
                                          "after": a["gap"]} for b, a in zip(before, after)]})
        added = points[dec.named[0]]
        gap = alternatives[0]["gap"]
        if len(dec.named) > 1 and settings.propose:
            proposal = experiments.propose(fom, targets[0], {n: points[n] for n in dec.named},
                                           float(np.mean([_noise(t) for t in targets])))
    cal = settings.calibration or targets[0].tag
    for g in gap + [g for a in alternatives for g in a["gap"]]:
        g["held_out"] = g["protocol"] != cal
    reason = dec.reason + nuisance_note(dec.named, lib, points)
    return DiscrepancyResult(dec.answer, reason, theta, loc, dec.scores, b_score, gap, added, fom.runs,
                             time.perf_counter() - t0, evidence, alternatives, proposal, detect)


def detection(lin: Linearisation, fitted, settings: Settings, power: float = 0.9, shapes: dict | None = None) -> list:
    """What these data can detect: per candidate and node of its shape range, the smallest
    strength (a multiple of the reference's; for a log-scaled one, in either direction) at
    which the likelihood-ratio test at the naming's level flags it in ``power`` of noise
    draws (:func:`naming.detectable` on the signatures of ``lin``, the linearisation at
    strength 1, with the best-fitting model's residuals as the noise). A necessary
    condition of naming: the naming also asks for a margin over the other candidates.
    ``shapes`` (candidate name -> SI shape values): at these shapes instead of the nodes,
    on the signature interpolated between them (:func:`naming.interpolate`).
    Rows: name, shape_parameter, shape (SI; None without one), strength (None: not
    detectable at any strength, its signature lies in the baseline's span)."""
    b_fit, fits, (sizes, _, _) = fitted
    best = min([b_fit] + list(fits), key=lambda f: f.ssr)
    lib = candidates_of(settings)
    level = settings.alpha / max(len(lib), 1)
    out = []
    for c, nodes in zip(lib, lin.nodes):
        if c.shape is not None and shapes and c.name in shapes:
            at = [float(np.log(v)) for v in shapes[c.name]]
            nodes = [(z, naming.interpolate(sorted(nodes, key=lambda n: n[0]), z)) for z in at]
        for z, S in nodes:
            a = naming.detectable(lin.J, S, best.residual, sizes, 1 if c.shape is None else 2, level, power)
            out.append({"name": c.name, "shape_parameter": None if c.shape is None else c.shape.parameter,
                        "shape": None if z is None else float(np.exp(z)),
                        "strength": float(a) if np.isfinite(a) else None})
    return out


def nuisance_note(named, lib, points) -> str:
    """The sentence an answer gains where a named candidate is an error of the stated
    geometry: the geometry the data fit, and that it is to be measured again rather than
    read as missing physics."""
    out = []
    for n in named:
        c = lib[_index(lib, n)]
        if c.nuisance:
            f = points[n][c.parameter]
            out.append(f"{n} is not missing physics: the data fit the stated "
                       f"{n.removesuffix(' error')} times {f:.3f} "
                       f"({100 * (f - 1):+.1f} %); measure it again before adding an effect")
    return "".join(f"; {o}" for o in out)


def _index(lib, name) -> int:
    return next(i for i, c in enumerate(lib) if c.name == name)


def _shape_si(f) -> float | None:
    return None if f.shape is None else float(np.exp(f.shape))


def _point(theta, free, c, f) -> dict:
    """The parameters of candidate c at its fit f: baseline shifted, effect switched on."""
    return c.apply(_shifted(theta, free, f.delta), f.strength, _shape_si(f))


def _shifted(theta: dict, free, delta) -> dict:
    """theta with the free parameters scaled by exp(delta) (log changes)."""
    return theta | {n: cand_mod.value_of(theta, n) * float(np.exp(d)) for n, d in zip(free, delta)}
