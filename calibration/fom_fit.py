"""Calibration with the FOM in the loop, for data whose protocols no surrogate covers (a
lab's own rates, depths and holds).

Bounded least squares (trust-region reflective, ``scipy.optimize.least_squares``) on the
Eq. 16 objective, in the unit box of the free parameters (log scale), from Table 1 (or a
given start). The FOM marches on the step grid its adaptive control chose at the start
(``FomModel.frozen_steps``), so the responses are smooth in the parameters and finite
differences mean something (``passes`` > 1 refreezes them at each optimum and fits
again). With ``start_mesh`` coarser than ``mesh`` the fit runs first on that mesh (runs
several times cheaper) and then on ``mesh`` from its optimum, which needs few iterations.

Uncertainty: the Laplace approximation at the optimum with the AR(1)-effective noise model
of :mod:`uncertainty`; where the targets hold three or more specimens' curves, the
intervals come from the specimens' scatter about the mean curve instead
(``uncertainty.specimen_spread``, Student t). A parameter whose 95 % interval reaches
both ends of its bounds is not identifiable, one end: bounded on one side. Each objective
evaluation costs one FOM run per target; a Jacobian, one more per free parameter.
"""
from __future__ import annotations

import dataclasses
import logging
import time

import numpy as np
from scipy.optimize import lsq_linear

from oomech.calibration import models, search, uncertainty
from oomech.calibration import objective as objective_mod
from oomech.datasets.inputs import defaults
from oomech.errors import InputError
from oomech.fom.mesh import LEVELS
from oomech.fom.parameters import SPECS
from oomech.surrogate.curves import InputBox
from oomech.workers import Workers, default_count

log = logging.getLogger(__name__)

#: stopping tolerances of the FOM route's least squares (scipy's relative step in the unit
#: box and relative change of the cost): a step of 1e-4 of the box or a cost change of 1e-4
#: (a few hundredths of chi^2 at a few hundred effective residuals) is far below the
#: estimates' intervals, and every further iteration costs a FOM run per target and free
#: parameter (with the surrogate route's 1e-10 / 1e-12 the tutorial's fit crept along a
#: bound for eight more iterations)
XTOL, FTOL = 1e-4, 1e-4
#: with a start on a coarser mesh (``start_mesh``) that fit stops at 1e-3, and on ``mesh``
#: one Gauss-Newton step with its Jacobian follows (:func:`_correct`). On the tutorial's
#: data a full fit on the graded mesh from the coarse optimum moved it by c0 -0.2 %,
#: c_f +1.4 % and k_ref along its flat valley to the box's end, within the specimens'
#: intervals (c0 +-13 %, c_f +-2 %, k_ref [-53 %, 0]), in 44 runs on the graded mesh
#: (docs/tutorial.md)
START_TOL = 1e-3
#: the first trust radius in the unit box: a Gauss-Newton step across half the box is
#: tried at once (scipy's default from Table 1 is |u0| ~ 0.05, and doubling it to a step
#: that fits took four Jacobians on the tutorial's data)
INITIAL_RADIUS = 1.0

#: default search bounds (SI): the reference campaign's box (datasets/reference/gridded/spec.toml)
DEFAULT_BOUNDS = {"c0": (8.0e3, 3.2e4), "c_f": (60.0, 220.0), "c_fd": (70.0, 280.0), "nu": (1.1e6, 4.4e6),
                  "beta": (-200.0, -110.0), "k_ref": (3.3e-13, 1.3e-12)}


@dataclasses.dataclass(frozen=True)
class FomEstimate:
    name: str
    value: float
    sd_log: float             # sd of ln(value) (of value on a linear scale), Laplace
    interval: tuple           # 95 %, clipped to the bounds
    status: str               # identifiable | bounded on one side | not identifiable
    log_scale: bool
    bounds: tuple
    #: the sd from the sensor noise alone (Laplace) and from the specimens' scatter about
    #: the mean curve (uncertainty.specimen_spread; None: one curve or < 3 specimens)
    sd_log_noise: float = float("nan")
    sd_log_specimens: float | None = None
    #: what the interval rests on
    interval_basis: str = "sensor noise (Laplace, normal quantile)"


@dataclasses.dataclass(frozen=True)
class FomCalibration:
    targets: list
    space: object
    fit: search.Fit
    laplace: uncertainty.Laplace
    estimates: list
    predictions: list         # the FOM's curves at the optimum, per target
    quality: dict             # R^2, NRMSE, max errors per target (objective.fit_quality)
    fom_runs: int
    seconds: float
    route: str = "FOM in the loop"
    #: per target, the FOM's curves at the optimum on its own steps (time s, force uN,
    #: volume_zp, volume_op), for the figures
    curves: list = dataclasses.field(default_factory=list)

    @property
    def values(self) -> dict:
        return dict(self.fit.values)


def _box(free, held, bounds):
    names = tuple(free) + tuple(n for n in held if n not in free)
    lo, hi, lg = [], [], []
    for n in names:
        if n in free:
            if n not in bounds:
                raise InputError("free", f"no bounds for {n!r}; give them (defaults exist for "
                                         f"{', '.join(DEFAULT_BOUNDS)})")
            a, b = (float(x) for x in bounds[n])
            if not a < b:
                raise InputError(f"bounds.{n}", f"needs low < high, got [{a:g}, {b:g}]")
        else:
            a = b = float(held[n])
            a, b = (a - 1.0, a + 1.0) if a == 0 else sorted((0.5 * a, 2.0 * a))
        lo.append(a)
        hi.append(b)
        lg.append(bool(a > 0 and b > 0))
    return InputBox(names, np.array(lo), np.array(hi), np.array(lg))


def calibrate(targets, free=("c0", "k_ref"), held=None, bounds=None, objective=objective_mod.Objective(),
              mesh: str = "coarse", solver=None, start=None, max_nfev: int = 30, diff_step: float = 1e-3,
              passes: int = 1, progress=None, workers: int | None = None,
              start_mesh: str | None = None) -> FomCalibration:
    """Fit ``free`` to ``targets`` (calibration.targets.Target) with the FOM; see the
    module docstring. ``held``: values of other parameters (default Table 1);
    ``bounds``: name -> (low, high), default :data:`DEFAULT_BOUNDS`; ``start``: name ->
    value (default Table 1, clipped into the bounds); ``passes``: fits, each on the steps
    frozen at the previous one's optimum (the first at the start)."""
    t0 = time.perf_counter()
    free = tuple(free)
    if not free:
        raise InputError("free", "at least one parameter to calibrate")
    for n in free:
        if n not in SPECS:
            raise InputError("free", f"{n!r} is not a model parameter ('oomech params' lists them)")
    if not (isinstance(passes, int) and 1 <= passes <= 5):
        raise InputError("passes", f"allowed range is [1, 5], got {passes!r}")
    if not (isinstance(max_nfev, int) and 1 <= max_nfev <= 1000):
        raise InputError("max_nfev", f"allowed range is [1, 1000], got {max_nfev!r}")
    bounds = dict(DEFAULT_BOUNDS, **(bounds or {}))
    held = {n: v for n, v in (held or {}).items() if n not in free}
    box = _box(free, held, bounds)
    space = models.ParameterSpace(box, free, held)
    start = dict(start or {})
    x0 = {n: float(np.clip(start.get(n, defaults([n])[n]), *sorted(bounds[n]))) for n in free}
    u0 = space.unit_of(x0)
    if start_mesh is not None and start_mesh not in LEVELS:
        raise InputError("start_mesh", f"must be one of {', '.join(LEVELS)} or None, got {start_mesh!r}")
    with Workers(default_count() if workers is None else workers) as pool:
        runs = 0
        if start_mesh is not None and _cells(start_mesh) < _cells(mesh):      # a start only on a coarser mesh
            pre = models.FomModel(box, targets, space, mesh=start_mesh, progress=progress, solver=solver, workers=pool)
            first = _fit(pre, targets, objective, space, box, free, u0, passes, diff_step, max_nfev, t0,
                         tol=START_TOL)
            u0, runs = first.fit.u, first.fom_runs
            log.info("FOM-in-the-loop on the %s mesh first: %d runs, %.0f s; now on the %s mesh from %s", start_mesh,
                     runs, first.seconds, mesh, {n: f"{v:.4g}" for n, v in first.values.items()})
        base = models.FomModel(box, targets, space, mesh=mesh, progress=progress, solver=solver, workers=pool)
        if runs:
            res = _correct(base, first, targets, objective, space, box, free, t0)
        else:
            res = _fit(base, targets, objective, space, box, free, u0, passes, diff_step, max_nfev, t0)
        return dataclasses.replace(res, fom_runs=res.fom_runs + runs)


def _fit(base, targets, objective, space, box, free, u0, passes, diff_step, max_nfev, t0,
         tol: float | None = None) -> FomCalibration:
    u, runs = u0, 0
    for k in range(passes):
        # the steps the adaptive control takes at the current point, frozen: smooth in the
        # parameters; refrozen at the first optimum, so data and model share a grid near it
        fm = base.frozen_steps(u)
        fit = search.calibrate(fm, objective, global_method="none", starts=0, start=u, diff_step=diff_step,
                               max_nfev=max_nfev, xtol=tol or XTOL, ftol=tol or FTOL,
                               initial_radius=INITIAL_RADIUS)
        runs += len(fm.runs) + len(targets)
        log.info("FOM-in-the-loop pass %d: objective %.4g, %s", k + 1, fit.objective,
                 {n: f"{v:.4g}" for n, v in fit.values.items()})
        u = fit.u
    return _finish(fit, fm, targets, objective, space, box, free, runs, t0)


def _correct(base, first, targets, objective, space, box, free, t0) -> FomCalibration:
    """One Gauss-Newton step on ``base``'s mesh from the coarse fit ``first``'s optimum,
    with the coarse Jacobian (the mesh shifts the responses more than their sensitivities),
    taken if it lowers the objective; the uncertainty from that Jacobian and the residuals
    on ``base``'s mesh. Three rounds of runs: the step grid, the start, the step."""
    u0, J = first.fit.u, first.fit.jacobian
    fm = base.frozen_steps(u0)
    p0 = fm.predict(u0[None, :])
    r0 = objective.residuals(fm.targets, p0)[0]
    step = lsq_linear(J, -r0, bounds=(-1.0 - u0, 1.0 - u0)).x
    u1 = np.clip(u0 + step, -1.0, 1.0)
    p1 = fm.predict(u1[None, :])
    r1 = objective.residuals(fm.targets, p1)[0]
    took = float(r1 @ r1) < float(r0 @ r0)
    u, r, preds = (u1, r1, p1) if took else (u0, r0, p0)
    if not took:                          # the recorded runs end at the rejected step: rerun the start
        preds = fm.predict(u0[None, :])
    log.info("one Gauss-Newton step on the %s mesh with the coarser mesh's Jacobian: objective %.4g -> %.4g (%s)",
             base.mesh, float(r0 @ r0), float(r1 @ r1), "taken" if took else "refused")
    fit = search.Fit(u.copy(), space.values(u), float(r @ r), r.copy(), np.asarray(J, float).copy(),
                     2 * len(targets), time.perf_counter() - t0,
                     f"least squares on a coarser mesh, then one Gauss-Newton step on the {base.mesh} mesh",
                     ((u0.copy(), float(r0 @ r0)),))
    # the step grid's runs (one per target, not recorded by the copy) and every run on it
    runs = len(targets) + len(fm.runs)
    return _finish(fit, fm, targets, objective, space, box, free, runs, t0, preds=preds)


def _finish(fit, fm, targets, objective, space, box, free, runs, t0, preds=None) -> FomCalibration:
    """Uncertainty, curves and estimates at ``fit``'s optimum on ``fm``'s steps (``preds``:
    the FOM there, if already run as ``fm``'s last runs)."""
    lap = uncertainty.laplace(fit, objective, fm.targets)
    spread = uncertainty.specimen_spread(fit, objective, fm.targets)
    if preds is None:
        preds = fm.predict(fit.u[None, :])
        runs += len(targets)
    curves = [{"time": ds.step_time.values, "force": ds.force_step.values, "volume_zp": ds.volume_zp_step.values,
               "volume_op": ds.volume_op_step.values} for _, _, ds in fm.runs[-len(targets):]]
    preds = [{q: v[0] for q, v in p.items()} for p in preds]
    est = []
    for j, n in enumerate(free):
        i = space.idx[j]
        lo, hi, lg = float(box.low[i]), float(box.high[i]), bool(box.log[i])
        half = 0.5 * ((np.log(hi) - np.log(lo)) if lg else (hi - lo))
        sd_noise = float(lap.sd_u[j] * half)
        sd_spec = None if spread is None else float(spread.sd_u[j] * half)
        # the specimens' scatter includes their noise: it is the interval's basis where known
        sd, q, basis = ((sd_noise, 1.96, "sensor noise (Laplace, normal quantile)") if spread is None else
                        (sd_spec, spread.t95, f"specimen scatter ({spread.n_specimens} specimens, Student t "
                                              f"with {spread.n_specimens - 1} degrees of freedom)"))
        v = fit.values[n]
        c, a, b = (np.log(v), np.log(lo), np.log(hi)) if lg else (v, lo, hi)
        ends = (c - q * sd, c + q * sd)
        iv = tuple(float(np.exp(x)) if lg else float(x) for x in np.clip(ends, a, b))
        status = ("not identifiable" if ends[0] <= a and ends[1] >= b else
                  "bounded on one side" if ends[0] <= a or ends[1] >= b else "identifiable")
        est.append(FomEstimate(n, float(v), sd, iv, status, lg, (lo, hi), sd_noise, sd_spec, basis))
    secs = time.perf_counter() - t0
    log.info("FOM-in-the-loop calibration: objective %.4g, %d FOM runs, %.0f s", fit.objective, runs, secs)
    return FomCalibration(list(targets), space, fit, lap, est, preds, objective_mod.fit_quality(targets, preds),
                          runs, secs, curves=curves)


def _cells(level: str) -> int:
    """A mesh level's arc cells times ZP layers (its size, to order the levels)."""
    n, n_pole, m = LEVELS[level]
    return (n + n_pole) * m
