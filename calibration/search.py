"""The search: a global method over the box, then multi-start bounded least squares.

Differential evolution (``scipy.optimize.differential_evolution``, vectorised so a
surrogate evaluates a whole population at once) finds the basin; ``least_squares``
(trust-region reflective, bounds [-1, 1]) polishes from its best point and from a few
Sobol starts; the best result wins. Nothing is modified in place.
"""
from __future__ import annotations

import dataclasses
import logging
import time

import numpy as np
from scipy.optimize import differential_evolution, least_squares
from scipy.stats import qmc

from oomech.errors import InputError

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Fit:
    u: np.ndarray             # unit coordinates of the free parameters
    values: dict              # physical values of the free parameters
    objective: float
    residuals: np.ndarray
    jacobian: np.ndarray      # d residuals / d u at the optimum
    n_evals: int
    seconds: float
    method: str
    starts: tuple             # (start u, final objective) of every local run


def _fun(model, objective):
    def res(u):
        return objective.residuals(model.targets, model.predict(u[None, :]))[0]

    def obj_batch(U):            # DE vectorised: U is (p, S)
        r = objective.residuals(model.targets, model.predict(np.asarray(U).T))
        return np.sum(r ** 2, axis=-1)
    return res, obj_batch


def _batched_jacobian(model, objective, res, diff_step):
    """``res`` that remembers its last point, and a forward-difference Jacobian that asks the
    model for all perturbed rows in one batch (which a model with worker processes runs in
    parallel). The steps are scipy's '2-point' ones in the unit box: ``diff_step`` towards
    the box's inside."""
    last = {}

    def fun(u):
        r = res(u)
        last["u"], last["r"] = np.array(u, float), r
        log.info("least squares: objective %.6g at u = %s", float(np.sum(r ** 2)), np.round(u, 4).tolist())
        return r

    def jac(u):
        u = np.asarray(u, float)
        f0 = last["r"] if "u" in last and np.array_equal(last["u"], u) else fun(u)
        h = diff_step * np.where(u >= 0.0, 1.0, -1.0)
        h = np.where(np.abs(u + h) > 1.0, -h, h)
        R = objective.residuals(model.targets, model.predict(u[None, :] + np.diag(h)))
        return ((R - f0[None, :]) / h[:, None]).T
    return fun, jac


def least_squares_from(model, objective, u0, diff_step=1e-4, max_nfev=200, xtol=1e-10, ftol=1e-12,
                       initial_radius=None):
    """Bounded least squares (trust-region reflective) from ``u0``; a model with more than
    one worker process gets its finite-difference Jacobians in one parallel batch.
    ``xtol``, ``ftol``: scipy's relative step and cost-change tolerances.
    ``initial_radius``: the first trust radius in the unit box. scipy starts at |u0|, which
    from the box's centre (Table 1) is a few hundredths, so that the radius has to double
    for several Jacobians before a Gauss-Newton step fits; the search then runs in
    coordinates shifted by a constant so that |u0| is this radius (None: unshifted)."""
    res, _ = _fun(model, objective)
    jac = "2-point"
    workers = getattr(model, "workers", None)
    if workers is not None and workers.n > 1:
        res, jac = _batched_jacobian(model, objective, res, diff_step)
    u0 = np.clip(np.asarray(u0, float), -1, 1)
    shift = np.zeros_like(u0)
    if initial_radius is not None:
        shift[:] = initial_radius / np.sqrt(u0.size)
    f = (lambda z: res(z - shift))
    j = jac if isinstance(jac, str) else (lambda z: jac(z - shift))
    r = least_squares(f, u0 + shift, jac=j, bounds=(-1.0 + shift, 1.0 + shift), method="trf", diff_step=diff_step,
                      x_scale=1.0, max_nfev=max_nfev, xtol=xtol, ftol=ftol, gtol=1e-10)
    r.x = r.x - shift
    return r


def calibrate(model, objective, seed: int = 0, starts: int = 4, global_method: str = "de", start=None,
              diff_step: float = 1e-4, popsize: int = 20, maxiter: int = 200, max_nfev: int = 200,
              xtol: float = 1e-10, ftol: float = 1e-12, initial_radius=None) -> Fit:
    """Calibrate ``model`` (see :mod:`oomech.calibration.models`) in its unit box; ``xtol``,
    ``ftol``, ``initial_radius``: of the local searches (:func:`least_squares_from`)."""
    if global_method not in ("de", "none"):
        raise InputError("global_method", f"must be 'de' or 'none', got {global_method!r}")
    t0 = time.perf_counter()
    p = model.space.dim
    n0 = model.n_evals
    firsts = []
    if start is not None:
        firsts.append(np.asarray(start, float))
    if global_method == "de":
        _, obj_batch = _fun(model, objective)
        de = differential_evolution(obj_batch, [(-1.0, 1.0)] * p, seed=seed, popsize=popsize, maxiter=maxiter,
                                    tol=1e-10, polish=False, vectorized=True, updating="deferred", init="sobol")
        firsts.append(de.x)
        log.info("differential evolution: objective %.4g after %d evaluations", de.fun, de.nfev)
    if starts:
        firsts += list(qmc.Sobol(p, seed=seed).random(starts) * 2 - 1)
    best, runs = None, []
    for u0 in firsts:
        r = least_squares_from(model, objective, u0, diff_step, max_nfev, xtol=xtol, ftol=ftol,
                               initial_radius=initial_radius)
        val = float(np.sum(r.fun ** 2))
        runs.append((np.asarray(u0).copy(), val))
        if best is None or val < best[0]:
            best = (val, r)
    val, r = best
    method = ("differential evolution + " if global_method == "de" else "") + f"least squares from {len(firsts)} starts"
    return Fit(r.x.copy(), model.space.values(r.x), val, r.fun.copy(), r.jac.copy(), model.n_evals - n0,
               time.perf_counter() - t0, method, tuple(runs))
