"""Numerical uncertainty of the estimate: the FOM's time- and mesh-discretisation errors.

The FOM is run at the estimate on the steps the adaptive control chose, and again with
every step bisected once and twice. The observed order p = log2(|y - y_2| / |y_2 - y_4|)
(force, over the data's sample times) gives the Richardson estimate of the error of the
response the calibration used, e = (y - y_2) 2^p / (2^p - 1); p is clipped to
[``MIN_ORDER``, 2] (backward Euler's formal order is 1; on the coarse relaxation the
observed one is 0.65-0.67 on the step times, tests/test_numerical.py, and 0.86 on the
10 Hz grid, the verification's time_error). The estimate moves by the
linearised weighted least-squares response to that error, du = (J^T Lambda J)^-1
J^T Lambda e (Lambda the likelihood's row weights, J the Jacobian of the Laplace
approximation), which enters the uncertainty as the systematic covariance du du^T: the
numerical part u_num of an ASME V&V 20 validation uncertainty.

On the coarse mesh with the default step control this part is not small: the force
error is several times the RMS of 0.2 uN sensor noise, largest early in the hold.
Synthetic data made by the same discretisation share most of it, so for them the part is
conservative; for measured data it is the honest part.

The mesh part (:func:`mesh_discretisation`) is the same construction in space: the FOM at
the estimate on its mesh and on the next finer one (:func:`oomech.fom.mesh.finer`), both
on the steps the adaptive control chose on the first, so the difference holds no time
error. The finer run is the reference (a two-grid estimate), so the finer mesh's own error
is left out: for the reference campaign's ZP volume curves it was a fifth to a seventh of
the coarse mesh's (default -> fine against coarse -> default, two samples;
benchmarks/zp_mesh_error.json). On the coarse mesh the part is not small: from coarse to
default those curves move by 0.3-1.5 pp, the force by 2-3 % of its peak
(benchmarks/zp_kinks.json).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from oomech.calibration.uncertainty import block_sizes
from oomech.errors import InputError
from oomech.fom import mesh as mesh_mod
from oomech.fom import solver
from oomech.fom.solver import bisected  # noqa: F401  (re-exported: the refinement used here)

#: the smallest order the Richardson estimate assumes (a conservative floor when the three
#: runs do not show an asymptotic rate)
MIN_ORDER = 0.5


@dataclasses.dataclass(frozen=True)
class TimeDiscretisation:
    error: np.ndarray          # Richardson estimate of the residuals' discretisation error
    shift: np.ndarray          # du: the estimate's linearised response to it (unit coordinates)
    cov_u: np.ndarray          # du du^T
    order: dict                # target tag -> observed order (force), clipped
    force_error_rms: dict      # target tag -> RMS of the force error / RMS of the force residual


@dataclasses.dataclass(frozen=True)
class MeshDiscretisation:
    error: np.ndarray          # two-grid estimate of the residuals' mesh error (mesh minus finer)
    shift: np.ndarray          # du: the estimate's linearised response to it (unit coordinates)
    cov_u: np.ndarray          # du du^T
    mesh: str                  # the FOM's mesh
    finer: str                 # the reference mesh
    force_error_rms: dict      # target tag -> RMS of the force error / RMS of the force residual


def observed_order(y1, y2, y4) -> float:
    """log2(|y1 - y2| / |y2 - y4|) for responses on steps h, h/2, h/4, clipped to
    [MIN_ORDER, 2]; MIN_ORDER when the differences do not shrink (2 when there are none)."""
    p = solver.observed_order(y1, y2, y4)
    if np.isfinite(p):
        return float(np.clip(p, MIN_ORDER, 2.0))
    return MIN_ORDER if np.linalg.norm(np.subtract(y1, y2)) > 0.0 else 2.0


def _first(pred) -> list:
    """The first (here the only) row of each target's predictions."""
    return [{q: np.asarray(v)[0] for q, v in d.items()} for d in pred]


def _residual_blocks(objective, targets) -> list:
    """Per target, each quantity's slice of the stacked residuals."""
    sizes, out, n = iter(block_sizes(objective, targets)), [], 0
    for _ in targets:
        blocks = {}
        for q in objective.quantities:
            m = next(sizes)
            blocks[q] = slice(n, n + m)
            n += m
        out.append(blocks)
    return out


def _at_point(fom_model, objective, u) -> tuple:
    """The model's copy with exact FE volumes, its residuals at ``u`` (one run per target,
    the adaptive steps) and each run's step times after 0 (None where it failed)."""
    base = fom_model.with_exact_volumes()
    r = objective.residuals(fom_model.targets, _first(base.predict(np.asarray(u, float)[None, :])))
    steps = tuple(ds.step_time.values[1:] if ds.attrs["status"] == "ok" else None
                  for _, _, ds in base.runs[-len(fom_model.targets):])
    return base, r, steps


def time_discretisation(fom_model, objective, u, jacobian, row_weights) -> TimeDiscretisation:
    """Three FOM runs per target at ``u`` (adaptive steps, bisected once, twice; exact FE
    volumes, smooth in the solution), the Richardson error of the first and its effect
    on the estimate. Targets whose runs failed contribute no error."""
    targets = fom_model.targets
    u = np.asarray(u, float)
    base, r1, steps = _at_point(fom_model, objective, u)
    g2 = tuple(None if st is None else bisected(st) for st in steps)
    g4 = tuple(None if g is None else bisected(g) for g in g2)
    r2 = objective.residuals(targets, _first(base.on_steps(g2).predict(u[None, :])))
    r4 = objective.residuals(targets, _first(base.on_steps(g4).predict(u[None, :])))
    e = np.zeros_like(r1)
    order, rms = {}, {}
    for t, g, blocks in zip(targets, g2, _residual_blocks(objective, targets)):
        if g is None:
            order[t.tag], rms[t.tag] = float("nan"), float("nan")
            continue
        f = blocks["force"]
        p = observed_order(r1[f], r2[f], r4[f])
        for sl in blocks.values():
            e[sl] = solver.richardson_factor(p) * (r1[sl] - r2[sl])
        order[t.tag] = p
        rms[t.tag] = float(np.sqrt(np.nanmean(e[f] ** 2) / np.nanmean(r1[f] ** 2)))
    du = linear_shift(jacobian, row_weights, e)
    return TimeDiscretisation(e, du, np.outer(du, du), order, rms)


def mesh_discretisation(fom_model, objective, u, jacobian, row_weights, finer: str | None = None) -> MeshDiscretisation:
    """Two FOM runs per target at ``u`` (exact FE volumes): on the model's mesh with the
    adaptive steps, and on ``finer`` (default: the next level) on those same steps; the
    difference of their residuals is the mesh error of the first, and its effect on the
    estimate the mesh part of the numerical uncertainty. Targets whose first run failed
    contribute no error; rows where the finer run did not converge are left out."""
    ref = mesh_mod.finer(fom_model.mesh) if finer is None else finer
    allowed = mesh_mod.refinements(fom_model.mesh)
    if ref not in allowed:
        raise InputError("finer", f"must be a level finer than the FOM's {fom_model.mesh!r} "
                                  f"({', '.join(allowed) or 'none'}), got {ref!r}")
    targets = fom_model.targets
    u = np.asarray(u, float)
    base, r1, steps = _at_point(fom_model, objective, u)
    rf = objective.residuals(targets, _first(base.on_steps(steps).on_mesh(ref).predict(u[None, :])))
    e = np.where(np.isfinite(rf), r1 - rf, np.nan)
    rms = {}
    for t, st, blocks in zip(targets, steps, _residual_blocks(objective, targets)):
        if st is None:
            for sl in blocks.values():
                e[sl] = 0.0
            rms[t.tag] = float("nan")
            continue
        f = blocks["force"]
        rms[t.tag] = float(np.sqrt(np.nanmean(e[f] ** 2) / np.nanmean(r1[f] ** 2)))
    du = linear_shift(jacobian, row_weights, e)
    return MeshDiscretisation(e, du, np.outer(du, du), fom_model.mesh, ref, rms)


def linear_shift(jacobian, row_weights, e) -> np.ndarray:
    """(J^T Lambda J)^-1 J^T Lambda e over the rows where everything is finite: how far the
    weighted least-squares estimate moves when the model's residuals change by ``e``."""
    J = np.asarray(jacobian, float)
    lam = np.asarray(row_weights, float)
    e = np.asarray(e, float)
    ok = np.isfinite(e) & np.all(np.isfinite(J), axis=1) & np.isfinite(lam)
    A = J[ok].T @ (lam[ok, None] * J[ok])
    return np.linalg.lstsq(A, J[ok].T @ (lam[ok] * e[ok]), rcond=None)[0]
