"""Models seen by calibration: unit parameter vectors in, curves at the data's times out.

The search runs in the surrogate's box, in unit coordinates u in [-1, 1]^p of the free
parameters (log scale where the campaign sampled on a log scale). The other inputs are
the target's mean geometry and fixed values. :class:`SurrogateModel` evaluates whole
batches at once; :class:`FomModel` runs the full model for each row (same interface,
so the search, the uncertainty and the verification never care which one they hold).
"""
from __future__ import annotations

import functools
import logging

import numpy as np

from oomech.datasets import synth
from oomech.errors import InputError
from oomech.fom import mesh as mesh_mod
from oomech.fom import protocol as protocol_mod
from oomech.fom import spaces
from oomech.fom.parameters import Parameters
from oomech.fom.simulate import simulate
from oomech.fom.solver_table import solver_settings
from oomech.surrogate import history
from oomech.workers import Workers

log = logging.getLogger(__name__)


class ParameterSpace:
    """Free parameters in unit coordinates of the surrogate box; the rest held."""

    def __init__(self, box, free, held: dict):
        self.box = box
        names = list(box.names)
        for f in free:
            if f not in names:
                raise InputError("free", f"{f!r} is not an input of the surrogate; inputs are {', '.join(names)}")
            if f in ("D", "t_zp"):
                raise InputError("free", "geometry (D, t_zp) comes from the data, it is not calibrated")
        self.free = tuple(free)
        self.idx = np.array([names.index(f) for f in free], int)
        self.held = dict(held)
        missing = [n for n in names if n not in self.free and n not in self.held and n not in ("D", "t_zp")]
        if missing:
            raise InputError("fixed", f"no value for the non-free input(s) {', '.join(missing)}")

    @property
    def dim(self) -> int:
        return len(self.free)

    def rows(self, U, geometry: dict) -> np.ndarray:
        """(n, p) unit vectors -> (n, d) physical inputs of the surrogate."""
        U = np.atleast_2d(U)
        names = self.box.names
        base = np.array([geometry.get(n, self.held.get(n, np.nan)) for n in names], float)
        X = np.tile(base, (U.shape[0], 1))
        full_u = self.box.to_unit(X)
        full_u[:, self.idx] = U
        X = self.box.from_unit(full_u)
        X[:, [names.index(n) for n in names if n not in self.free]] = base[[names.index(n) for n in names if n not in self.free]]
        return X

    def values(self, u) -> dict:
        """Physical values of the free parameters at one unit vector."""
        X = self.rows(np.atleast_2d(u), {})
        return {n: float(X[0, i]) for n, i in zip(self.free, self.idx)}

    def unit_of(self, values: dict) -> np.ndarray:
        x = np.array([[values.get(n, self.held.get(n, 1.0)) for n in self.box.names]], float)
        return self.box.to_unit(x)[0, self.idx]


def _interp_weights(t_grid, t):
    k = np.clip(np.searchsorted(t_grid, t) , 1, t_grid.size - 1)
    w = (t - t_grid[k - 1]) / (t_grid[k] - t_grid[k - 1])
    return k, np.clip(w, 0.0, 1.0)


class SurrogateModel:
    name = "surrogate"

    def __init__(self, surrogate, targets, space: ParameterSpace, member: int | None = None):
        self.s = surrogate
        self.member = member
        self.targets = list(targets)
        self.space = space
        self.n_evals = 0
        self._plan = []
        for t in self.targets:
            geo = {"D": t.D, "t_zp": t.t_zp}
            bad = surrogate.box.outside(space.rows(np.zeros((1, space.dim)), geo))
            if bad:
                raise InputError("data", f"{t.tag}: " + "; ".join(bad))
            self._plan.append(self._entry(t, geo))

    @staticmethod
    def _weights(t_grid, t) -> dict:
        """Interpolation weights from the model's points ``t_grid`` to each quantity's times of target ``t``."""
        return {q: _interp_weights(t_grid, tt) for q, tt in
                (("force", t.time), ("volume_zp", t.image_time), ("volume_op", t.image_time))}

    def _entry(self, t, geo):
        tag = self.s.tag_for(t.case, t.protocol)
        return tag, geo, self._weights(self.s.times(tag, t.D), t)

    def predict(self, U) -> list:
        U = np.atleast_2d(U)
        self.n_evals += U.shape[0]
        out = []
        for tag, geo, w in self._plan:
            X = self.space.rows(U, geo)
            curves = self.s.predict(X, spread=False, check=False, member=self.member,
                                   precision="auto")   # float64 where least squares differences it
            out.append({q: _interpolated(curves[(tag, q)], k, a) for q, (k, a) in w.items()})
        return out


def _interpolated(Y, k, a) -> np.ndarray:
    """Rows of curves Y (n, points) at the times of the weights (k, a) of :func:`_interp_weights`."""
    return (1 - a) * Y[:, k - 1] + a * Y[:, k]


class HistorySurrogateModel(SurrogateModel):
    """The history surrogate (:class:`oomech.surrogate.history.HistoryModel`) at the same
    unit vectors: each target under its own protocol, on the model's points for that
    protocol, interpolated to the target's times. Refused by name where the model does
    not cover a target (its case, its history's class, its geometry)."""

    def _entry(self, t, geo):
        prot = protocol_mod.named(t.protocol, t.D)
        why = self.s.refusal(t.case, prot, geo)
        if why:
            raise InputError("data", f"{t.tag}: {why}")
        ts = self.s.grid_times(prot)
        return self.s.cases.index(t.case), geo, ts, prot(ts), self._weights(ts, t)

    def predict(self, U) -> list:
        U = np.atleast_2d(U)
        n = U.shape[0]
        self.n_evals += n
        out = []
        for case, geo, ts, delta, w in self._plan:
            unit = self.s.box.to_unit(self.space.rows(U, geo))
            seqs = history.Sequences(self.s.cases, np.full(n, case), unit, (ts,) * n, (delta,) * n,
                                     (np.zeros((ts.size, 3)),) * n)
            Y = np.stack(self.s.predict(seqs, member=self.member))          # (n, points, 3)
            out.append({q: _interpolated(Y[:, :, j], *w[q]) for j, q in enumerate(history.OUTPUTS)})
        return out


def surrogate_model(surrogate, targets, space: ParameterSpace, member: int | None = None):
    """The calibration model of ``surrogate``: :class:`HistorySurrogateModel` for a history
    surrogate, else :class:`SurrogateModel`."""
    cls = HistorySurrogateModel if isinstance(surrogate, history.HistoryModel) else SurrogateModel
    return cls(surrogate, targets, space, member=member)


def members(surrogate) -> int:
    """The number of ensemble members of either kind of surrogate."""
    return len(surrogate.members) if isinstance(surrogate, history.HistoryModel) else int(surrogate.ensemble.members)


@functools.lru_cache(maxsize=8)
def _spaces(case: str, D: float, t_zp: float, mesh: str):
    """The FE spaces of one specimen's mesh, for measuring a run's volumes on images."""
    return spaces.build_spaces(mesh_mod.build(case, mesh_mod.Geometry(D, t_zp), mesh))


def fom_run(values: dict, t, mesh: str, imaging: bool, solver: dict, step_times):
    """One FOM run for target ``t`` at the parameter ``values``: (its Dataset without
    fields, the curves at the target's times). A module-level function, so that worker
    processes can run it. ``imaging``: volumes measured on pixelised images like the
    target's (when it has ``pixel_um``)."""
    geo = mesh_mod.Geometry(t.D, t.t_zp)
    fields = bool(imaging and getattr(t, "pixel_um", None) is not None)
    ds = simulate(t.case, protocol_mod.named(t.protocol, t.D), Parameters(values), mesh=mesh, geometry=geo,
                  fields=fields, solver=solver, step_times=step_times)
    if ds.attrs["status"] != "ok":
        log.warning("FOM run at %s failed: %s (using what converged)", values, ds.attrs["reason"])
    ts = ds.step_time.values
    d = {}
    for q, tt in (("force", t.time), ("volume_zp", t.image_time), ("volume_op", t.image_time)):
        v = np.interp(tt, ts, ds[f"{q}_step"].values)
        v[tt > ts[-1] + 1e-9] = np.nan         # beyond what converged
        d[q] = v
    if fields:
        iv = synth.imaged_volumes(ds, _spaces(t.case, float(t.D), float(t.t_zp), mesh), t.image_time, t.pixel_um)
        d["volume_zp"], d["volume_op"] = iv[:, 0], iv[:, 1]
        ds = ds.drop_vars([v for v in ds.data_vars if "node" in ds[v].dims])
    return ds, d


class FomModel:
    """The full model at the same unit vectors (one simulation per row and target)."""
    name = "fom"

    def __init__(self, box, targets, space: ParameterSpace, mesh="coarse", progress=None, imaging=True,
                 step_times=None, solver=None, workers=None):
        """``imaging``: for targets whose volumes come from images (``pixel_um``), the FOM's
        volumes are measured the same way (torus cubature on pixelised images), so model
        and data share the measurement operator and its systematic error. ``step_times``:
        per target, the times to march on (None: the adaptive step control); see
        :meth:`frozen_steps`. ``solver``: the solver table of every run (as a campaign's
        [solver]; ``simulate(..., solver=...)``), so the FOM is the one a surrogate learned.
        ``workers``: a :class:`oomech.workers.Workers` pool that runs the rows and targets
        of a batch (a finite-difference Jacobian) in parallel, shared by the copies this
        model derives (None: one process)."""
        solver_settings(solver)                     # validated now, not at the first run
        self.solver = dict(solver or {})
        self.box = box
        self.imaging = bool(imaging)
        self.targets = list(targets)
        self.space = space
        self.mesh = mesh
        self.n_evals = 0
        self.progress = progress
        self.step_times = tuple(step_times) if step_times is not None else (None,) * len(self.targets)
        self.workers = workers if workers is not None else Workers(1)
        self.runs = []            # (u, target tag, Dataset) of every run, for the reports

    def _derived(self, **kw) -> "FomModel":
        args = dict(mesh=self.mesh, progress=self.progress, imaging=self.imaging, step_times=self.step_times,
                    solver=self.solver, workers=self.workers)
        return FomModel(self.box, self.targets, self.space, **dict(args, **kw))

    def on_steps(self, step_times) -> "FomModel":
        """A copy marching target j on ``step_times[j]`` (None: the adaptive control)."""
        return self._derived(step_times=tuple(step_times))

    def on_mesh(self, mesh: str) -> "FomModel":
        """A copy running on the refinement level ``mesh`` (the same targets, steps and solver)."""
        return self._derived(mesh=mesh)

    def with_exact_volumes(self) -> "FomModel":
        """A copy whose volumes are the exact FE ones (no imaging); it shares only the worker pool."""
        return self._derived(imaging=False)

    def frozen_steps(self, u) -> "FomModel":
        """A copy that marches every target on the step times the adaptive control chose
        at ``u`` (one run per target). The adaptive control's choices depend on Newton
        iteration counts, so its responses jump (by the time-discretisation error, tens
        of chi^2 units at 0.2 uN sensor noise) when a parameter changes a little; on
        frozen steps they are smooth, as finite differences and trust regions need. A
        target whose run at ``u`` failed keeps the adaptive control."""
        n = len(self.targets)
        out = self.workers.map(fom_run, [self._values(u, t) for t in self.targets], self.targets, [self.mesh] * n,
                               [False] * n, [self.solver] * n, [None] * n)
        grids = [ds.step_time.values.copy() if ds.attrs["status"] == "ok" else None for ds, _ in out]
        return self.on_steps(grids)

    def _values(self, u, t) -> dict:
        X = self.space.rows(np.atleast_2d(u), {"D": t.D, "t_zp": t.t_zp})[0]
        return {n: float(v) for n, v in zip(self.box.names, X) if n not in ("D", "t_zp")}

    def _steps_of(self, t):
        return next(g for x, g in zip(self.targets, self.step_times) if x is t)

    def simulate(self, u, t):
        """The FOM's Dataset at ``u`` for target ``t`` (recorded in :attr:`runs`)."""
        ds = fom_run(self._values(u, t), t, self.mesh, False, self.solver, self._steps_of(t))[0]
        self.runs.append((np.array(u, float), t.tag, ds))
        return ds

    def predict(self, U) -> list:
        U = np.atleast_2d(U)
        jobs = [(u, t) for u in U for t in self.targets]
        n = len(jobs)
        out = self.workers.map(fom_run, [self._values(u, t) for u, t in jobs], [t for _, t in jobs],
                               [self.mesh] * n, [self.imaging] * n, [self.solver] * n,
                               [self._steps_of(t) for _, t in jobs])
        log.info("FOM batch of %d run(s): wall %s s, steps %s", n, [round(float(ds.attrs.get("wall_time_s", 0.0)))
                                                                     for ds, _ in out],
                 [int(ds.step_time.size - 1) for ds, _ in out])
        rows = [[] for _ in self.targets]
        for k, ((u, t), (ds, d)) in enumerate(zip(jobs, out)):
            j = k % len(self.targets)
            if j == 0:
                self.n_evals += 1
            self.runs.append((np.array(u, float), t.tag, ds))
            rows[j].append(d)
            if self.progress:
                self.progress(len(self.runs), t.tag)
        return [{q: np.stack([r[q] for r in rr]) for q in rr[0]} for rr in rows]
