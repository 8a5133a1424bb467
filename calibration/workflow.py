"""Calibration end to end: surrogate search, uncertainty, identifiability, FOM verification.

:func:`run` returns a :class:`CalibrationResult`; writing it to files is
:mod:`oomech.reports.calibration`'s job.
"""
from __future__ import annotations

import dataclasses
import logging
import time

import numpy as np

from oomech.calibration import models, search, uncertainty
from oomech.calibration import numerical as numerical_mod
from oomech.calibration import objective as objective_mod
from oomech.calibration import verify as verify_mod
from oomech.datasets.inputs import defaults
from oomech.errors import InputError
from oomech.fom import mesh as mesh_mod

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class ParameterEstimate:
    name: str
    value: float
    sd_log: float                 # total sd of ln(value) (of value for linear inputs): data + surrogate
    sd_log_data: float            # the Laplace (data) part
    sd_log_surrogate: float       # the ensemble-member part
    sd_log_numerical: float       # the FOM's time-discretisation part (calibration.numerical)
    interval: tuple               # 95 % interval, value -/+ 1.96 sd (physical), clipped to the box
    profile_interval: tuple       # 95 % profile-likelihood interval (physical), clipped to the box
    status: str                   # identifiable | bounded on one side | not identifiable
    log_scale: bool
    box: tuple
    sd_log_mesh: float = 0.0      # the FOM's mesh-discretisation part (``mesh_error``; 0 without)


@dataclasses.dataclass(frozen=True)
class CalibrationResult:
    targets: list
    space: object
    fit: search.Fit
    laplace: uncertainty.Laplace
    cov_members: np.ndarray
    profiles: list
    estimates: list
    surrogate_pred: list
    quality_surrogate: dict
    verification: object          # verify.Verification or None
    seconds: dict
    numerical: object = None      # numerical.TimeDiscretisation at the final point, or None
    mesh: object = None           # numerical.MeshDiscretisation at the final point, or None

    @property
    def values(self) -> dict:
        v = self.verification.values if self.verification is not None else self.fit.values
        return dict(v)


def default_held(surrogate, free) -> dict:
    """Non-free inputs: Table 1 value if inside the box, else the box centre."""
    held = {}
    for n, lo, hi, lg in zip(surrogate.box.names, surrogate.box.low, surrogate.box.high, surrogate.box.log):
        if n in free or n in ("D", "t_zp"):
            continue
        v = defaults([n])[n]
        held[n] = v if lo <= v <= hi else (float(np.sqrt(lo * hi)) if lg else 0.5 * (lo + hi))
    return held


def run(surrogate, targets, free=None, held=None, objective=objective_mod.Objective(), verify: str = "fom",
        mesh: str = "coarse", seed: int = 0, starts: int = 4, profile_points: int = 5, tol_force: float = 0.01,
        tol_volume_pp: float = 0.3, max_refine: int = 3, polish: int = 0, numerical: bool = True,
        mesh_error: bool = False, progress=None, solver=None) -> CalibrationResult:
    """Calibrate on the surrogate, estimate the uncertainty, verify on the FOM.

    ``mesh`` and ``solver`` (a solver table, ``simulate(..., solver=...)``) say which FOM
    verifies: the one whose campaign the surrogate learned.

    ``polish``: at most this many steps on the FOM's chi^2 after the verification and
    space mapping (verify.polish; it stops once chi^2 falls by less than 0.1; default 0:
    none, experimental: the steps can stop short of the FOM's optimum, see docs/calibration.md).
    When one ran, the data part of the uncertainty is the Laplace approximation with the
    FOM's residuals and Jacobian at the final point.

    ``numerical`` (with ``verify="fom"``): add the FOM's time-discretisation error at the
    final point to the uncertainty (:mod:`numerical`; three FOM runs per target, on 1, 2
    and 4 times the steps). ``mesh_error`` (with ``verify="fom"``): add its mesh-discretisation
    error too (two FOM runs per target, on ``mesh`` and on the next finer level, which costs
    about 4-5 times a run on ``mesh``; ``sd_log_mesh``)."""
    if not (isinstance(polish, int) and 0 <= polish <= 50):
        raise InputError("polish", f"allowed range is [0, 50] steps, got {polish!r}")

    if verify not in ("fom", "none"):
        raise InputError("verify", f"must be 'fom' or 'none', got {verify!r}")
    if mesh_error:
        if verify != "fom":
            raise InputError("mesh_error", "needs verify='fom' (it is the verifying FOM's error)")
        mesh_mod.finer(mesh)                     # a level with a finer one, checked before any run
    free = tuple(free) if free else tuple(n for n in surrogate.box.names if n not in ("D", "t_zp"))
    held = dict(default_held(surrogate, free), **(held or {}))
    space = models.ParameterSpace(surrogate.box, free, held)
    sm = models.surrogate_model(surrogate, targets, space)
    t0 = time.perf_counter()
    fit = search.calibrate(sm, objective, seed=seed, starts=starts)
    t1 = time.perf_counter()
    lap = uncertainty.laplace(fit, objective, sm.targets)
    cov_m = uncertainty.member_spread(surrogate, sm.targets, space, objective, fit)
    prof = uncertainty.profiles(sm, objective, fit, lap, points=profile_points)
    t2 = time.perf_counter()
    log.info("surrogate calibration: objective %.4g in %.1f s (%d evaluations); uncertainty %.1f s",
             fit.objective, t1 - t0, fit.n_evals, t2 - t1)
    sur_pred = [{q: v[0] for q, v in p.items()} for p in sm.predict(fit.u[None, :])]
    ver, num, mesh_num = None, None, None
    if verify == "fom":
        fm = models.FomModel(surrogate.box, targets, space, mesh=mesh, progress=progress, solver=solver)
        ver = verify_mod.verify(fit, sm, fm, objective, tol_force, tol_volume_pp, max_refine, polish)
        J = fit.jacobian
        if ver.fom_jacobian is not None and np.all(np.isfinite(ver.fom_jacobian)) \
                and np.all(np.isfinite(ver.fom_residuals)):
            J = ver.fom_jacobian
            lap = uncertainty.laplace(dataclasses.replace(fit, residuals=ver.fom_residuals, jacobian=J),
                                      objective, sm.targets)
        if numerical:
            num = numerical_mod.time_discretisation(fm, objective, ver.u, J, lap.row_weights)
            log.info("time-discretisation error of the FOM (force RMS / residual RMS): %s; estimate shift %s",
                     {k: round(v, 3) for k, v in num.force_error_rms.items()}, np.round(num.shift, 4))
        if mesh_error:
            mesh_num = numerical_mod.mesh_discretisation(fm, objective, ver.u, J, lap.row_weights)
            log.info("mesh-discretisation error of the FOM (%s against %s; force RMS / residual RMS): %s; "
                     "estimate shift %s", mesh_num.mesh, mesh_num.finer,
                     {k: round(v, 3) for k, v in mesh_num.force_error_rms.items()}, np.round(mesh_num.shift, 4))
    # intervals are centred on the final (FOM-verified, possibly refined) values
    est = estimates(space, fit.u if ver is None else ver.u, lap, cov_m, prof,
                    fom_curvature=ver is not None and ver.fom_jacobian is not None,
                    cov_num=None if num is None else num.cov_u, cov_mesh=None if mesh_num is None else mesh_num.cov_u)
    t3 = time.perf_counter()
    return CalibrationResult(list(targets), space, fit, lap, cov_m, prof, est, sur_pred,
                             objective_mod.fit_quality(targets, sur_pred), ver,
                             {"search": t1 - t0, "uncertainty": t2 - t1, "verification": t3 - t2, "total": t3 - t0}, num,
                             mesh_num)


def estimates(space, u, lap, cov_m, prof, fom_curvature: bool = False, cov_num=None, cov_mesh=None) -> list:
    """One estimate per free parameter, with the profile's status. The total sd adds
    the data (Laplace), surrogate (ensemble members) and numerical (``cov_num``, the FOM's
    time-discretisation error, see :mod:`numerical`; ``cov_mesh`` its mesh part) parts in quadrature. With ``fom_curvature``
    (the Laplace's data part comes from the FOM's Jacobian after steps on the FOM's chi^2,
    while the profiles are the surrogate's) the status is made stricter where the Laplace
    interval reaches the box: both ends -> not identifiable, one end -> bounded on one side.
    A parameter then counts as identifiable only if both the surrogate's profile and the
    FOM's curvature bound it (a weak direction such as nu-beta can look sharper on the
    surrogate than on the FOM). Without it the profile, the better global measure of the
    same model, decides alone. With ``cov_num`` or ``cov_mesh`` the same stricter rule applies to the total
    interval: the surrogate's profile knows nothing of the FOM's discretisation error."""
    box = space.box
    out = []
    for j, (name, pr) in enumerate(zip(space.free, prof)):
        i = space.idx[j]
        lo, hi, lg = box.low[i], box.high[i], bool(box.log[i])
        half = 0.5 * ((np.log(hi) - np.log(lo)) if lg else (hi - lo))
        sd_d = float(lap.sd_u[j] * half)
        sd_m = float(np.sqrt(max(cov_m[j, j], 0.0)) * half)
        sd_n = 0.0 if cov_num is None else float(np.sqrt(max(cov_num[j, j], 0.0)) * half)
        sd_h = 0.0 if cov_mesh is None else float(np.sqrt(max(cov_mesh[j, j], 0.0)) * half)
        sd = float(np.sqrt(sd_d ** 2 + sd_m ** 2 + sd_n ** 2 + sd_h ** 2))
        v = space.values(u)[name]
        a, b = (np.log(lo), np.log(hi)) if lg else (lo, hi)
        c = np.log(v) if lg else v
        ends = (c - 1.96 * sd, c + 1.96 * sd)
        iv = tuple(float(np.exp(x)) if lg else float(x) for x in np.clip(ends, a, b))
        status = pr.status
        strict = fom_curvature or cov_num is not None or cov_mesh is not None
        reach_lo, reach_hi = bool(ends[0] <= a) and strict, bool(ends[1] >= b) and strict
        if reach_lo and reach_hi:
            status = "not identifiable"
        elif (reach_lo or reach_hi) and status == "identifiable":
            status = "bounded on one side"

        def phys(uval):
            z = np.array(u, float)
            z[j] = uval
            return space.values(z)[name]
        out.append(ParameterEstimate(name, v, sd, sd_d, sd_m, sd_n, iv,
                                     (phys(pr.interval_u[0]), phys(pr.interval_u[1])), status, lg, (float(lo), float(hi)),
                                     sd_h))
    return out
