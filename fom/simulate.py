"""``simulate(case, protocol, params, ...)``: run the full-order model, return a Dataset.

The Dataset is the run schema every model shares (:mod:`oomech.schema`): outputs on the
10 Hz ``time`` grid over the converged part and at the converged steps (``step_time``),
parameters as ``param_<name>`` (SI), geometry, ``status`` ("ok" or "failed") and
``reason``; the FOM adds the mesh and solver statistics, the outflow, friction work and
Newton iterations per step, and with ``fields`` the field snapshots on ``step_time`` x
``node`` / ``zp_vertex`` / ``op_vertex`` / ``element``.
"""
from __future__ import annotations

import dataclasses
import logging
import time as _time

import numpy as np

from oomech import schema, tolerances
from oomech.errors import InputError
from oomech.fom import contact, postprocess, problem, solver, spaces
from oomech.fom import mesh as mesh_mod
from oomech.fom import protocol as protocol_mod
from oomech.fom import solver as solver_mod
from oomech.fom.parameters import Parameters

log = logging.getLogger(__name__)

SPHERE_RADIUS = 25.0          # µm (Ø 50 µm indenter)
#: default contact penalty, MPa/µm (see the penalty convergence check)
DEFAULT_PENALTY = 1.0
#: default wall-time budget of one run, s (the default mesh's longest protocol takes minutes)
DEFAULT_MAX_WALL = 3600.0


def obstacles(case: str, geometry: mesh_mod.Geometry):
    """delta -> rigid bodies. Compression: the upper plate moves down by delta D/2 (the
    quarter model's symmetry plane stands for the lower plate). Indentation: the sphere
    moves down by delta D towards a fixed support plate under the lower pole."""
    Ro, D = geometry.R_out, geometry.D
    if case == "compression":
        return lambda d: (contact.Plate(Ro - 0.5 * d * D, 1),)
    if case == "column":                        # verification column: D is its height
        return lambda d: (contact.Plate(D - d * D, 1),)
    return lambda d: (contact.Sphere(Ro + SPHERE_RADIUS - d * D, SPHERE_RADIUS), contact.Plate(-Ro, -1))


def relaxation_problem(level="coarse", params=None, penalty=DEFAULT_PENALTY):
    """The compression problem under the default relaxation protocol, with no time state:
    for checks and benchmarks that drive single Newton steps (``solver.advance``)."""
    cm = mesh_mod.build("compression", None, level)
    prot = protocol_mod.relaxation(cm.geometry.D)
    place = obstacles("compression", cm.geometry)
    return problem.CellProblem(spaces.build_spaces(cm), params or Parameters(), penalty,
                               lambda t: place(float(prot(t))))


def simulate(case="compression", protocol="relaxation", params=None, mesh=mesh_mod.DEFAULT_LEVEL, fields=False,
             geometry=None, penalty=DEFAULT_PENALTY, stepping=None, sample_rate=10.0, progress=None,
             step_times=None, solver=None, max_wall=DEFAULT_MAX_WALL):
    """Run the FOM and return an :class:`xarray.Dataset` (see module docstring).

    ``max_wall`` (s; None: no limit): the run's wall-time budget. A run that exceeds it,
    or whose step is cut below ``Stepping.dt_min``, stops with ``status = "failed"``,
    the reason, and the steps that converged.

    ``solver``: a solver table (``solver.SOLVER_RANGES``; e.g. ``solver.ACCURATE``, or a
    campaign's [solver]): tolerance overrides for this run, and Stepping fields replacing
    those of ``stepping``.

    ``step_times`` (s, increasing, ending at the protocol's end; e.g. another run's
    ``step_time``): march on these times instead of the adaptive step control, still
    cutting a step that fails. The adaptive control's choices depend on Newton iteration
    counts, so its responses jump by the time-discretisation error when a parameter
    changes a little; on a fixed grid they are smooth in the parameters, as finite
    differences need."""
    tol, step = solver_mod.solver_settings(solver)
    stepping = dataclasses.replace(stepping or solver_mod.Stepping(), **step)
    with tolerances.override(**tol):
        return _simulate(case, protocol, params, mesh, fields, geometry, penalty, stepping, sample_rate,
                         progress, step_times, max_wall)


def _simulate(case, protocol, params, mesh, fields, geometry, penalty, stepping, sample_rate, progress,
              step_times, max_wall):
    params = Parameters() if params is None else params
    if not isinstance(params, Parameters):
        params = Parameters(params)
    if isinstance(mesh, mesh_mod.CellMesh):
        cm = mesh
        if cm.case != case:
            raise InputError("mesh", f"was built for case {cm.case!r}, not {case!r}")
    else:
        cm = mesh_mod.build(case, geometry, mesh)
    geo = cm.geometry
    if isinstance(protocol, str):
        protocol = protocol_mod.named(protocol, geo.D)
    if not (np.isfinite(penalty) and penalty > 0):
        raise InputError("penalty", f"allowed range is (0, inf) MPa/um, got {penalty!r}")
    if max_wall is not None and not (isinstance(max_wall, (int, float)) and max_wall > 0):
        raise InputError("max_wall", f"allowed range is (0, inf] s or None, got {max_wall!r}")
    if not (np.isfinite(sample_rate) and sample_rate > 0):
        raise InputError("sample_rate", f"allowed range is (0, inf) Hz, got {sample_rate!r}")
    if step_times is not None:
        st = np.asarray(step_times, float).ravel()
        st = st[st > 0.0]
        if st.size == 0 or not np.all(np.isfinite(st)) or np.any(np.diff(st) <= 0) \
                or abs(st[-1] - protocol.duration) > 1e-9 * max(1.0, protocol.duration):
            raise InputError("step_times", f"must increase strictly and end at the protocol's end "
                                           f"({protocol.duration:g} s)")
        step_times = st
    wall0 = _time.perf_counter()
    S = spaces.build_spaces(cm)
    P = problem.CellProblem(S, params, penalty, None)
    traj = solver.integrate(P, protocol, obstacles(case, geo), stepping,
                            keep_fields=fields, progress=progress, step_times=step_times, max_wall=max_wall)
    wall = _time.perf_counter() - wall0
    return trajectory_dataset(traj, case, protocol, params, cm, S, P.timers, penalty, sample_rate, wall, fields,
                              extra_attrs=time_integration_attrs(stepping, step_times is not None))


def time_integration_attrs(stepping, fixed_steps: bool = False) -> dict:
    """The time-integration settings a run used, as Dataset attributes (netCDF has no
    None: a control that is off is written as 0)."""
    return {"viscous_substeps": int(tolerances.get().viscous_substeps),
            "viscous_scheme": str(tolerances.get().viscous_scheme),
            "viscous_stretch": str(tolerances.get().viscous_stretch),
            "time_scheme": str(tolerances.get().time_scheme),
            "step_force_tol_uN": 0.0 if fixed_steps or stepping.force_tol is None else float(stepping.force_tol),
            "step_volume_tol": 0.0 if fixed_steps or stepping.volume_tol is None else float(stepping.volume_tol),
            "step_force_rtol": 0.0 if fixed_steps or stepping.force_rtol is None else float(stepping.force_rtol),
            "step_max_delta": 0.0 if fixed_steps else float(stepping.max_delta_step),
            "step_slow_rate_per_s": 0.0 if fixed_steps else float(stepping.slow_rate),
            "step_slow_factor": 0.0 if fixed_steps else float(stepping.slow_factor),
            "fixed_step_times": int(bool(fixed_steps))}


def trajectory_dataset(traj, case, protocol, params, cm, S, timers, penalty, sample_rate, wall, fields,
                       model="fom", extra_attrs=None):
    """The run Dataset (:mod:`oomech.schema`) of a solver trajectory (also used by the
    POD-Galerkin ROM, whose trajectories have the same records)."""
    var = schema.variable
    rec = traj.records
    t_step = np.array([r.time for r in rec])
    its = np.array([r.iterations for r in rec])
    outputs = {"force": np.array([r.forces[0] for r in rec]),
               "volume_zp": np.array([r.volumes[0][0] / r.volumes[0][1] for r in rec]),
               "volume_op": np.array([r.volumes[1][0] / r.volumes[1][1] for r in rec])}
    step_vars = {
        "outflow_zp_step": var("step_time", np.cumsum([r.outflow for r in rec]), "um3",
                               "cumulative fluid volume that left the zona through its free surface"),
        "friction_work_step": var("step_time", np.cumsum([r.friction_work for r in rec]), "pJ",
                                  "cumulative work dissipated by contact friction (0 when frictionless)"),
        "volume_zp_abs_step": var("step_time", [r.volumes[0][0] for r in rec], "um3",
                                  "zona volume (quarter/half section revolved, 2 pi int J r dA)"),
        "newton_iterations": var("step_time", its, "1", "Newton iterations of each converged step"),
    }
    if case == "indentation":
        step_vars["support_force_step"] = var("step_time", [-r.forces[1] for r in rec], "uN",
                                              "reaction force on the support plate")
    coords = {}
    if fields:
        X = np.stack([r.x for r in rec])
        u = X[:, : S.n_u].reshape(len(rec), -1, 2)
        coords["node_r"] = ("node", S.node_xy[0], {"units": "um", "long_name": "reference radius of P2 nodes"})
        coords["node_z"] = ("node", S.node_xy[1], {"units": "um", "long_name": "reference height of P2 nodes"})
        step_vars["u_r"] = var(("step_time", "node"), u[..., 0], "um", "radial displacement")
        step_vars["u_z"] = var(("step_time", "node"), u[..., 1], "um", "axial displacement")
        step_vars["mu"] = var(("step_time", "zp_vertex"), X[:, S.mu_offset:S.p_offset], "MPa",
                              "fluid chemical potential in the zona")
        step_vars["p"] = var(("step_time", "op_vertex"), X[:, S.p_offset:], "MPa", "ooplasm pressure")
        step_vars["J"] = var(("step_time", "element"), [postprocess.element_J(S, x) for x in X], "1",
                             "element-mean volume ratio J")
        coords["element_in_zp"] = ("element", np.isin(np.arange(cm.t.shape[1]), cm.zp).astype(float),
                                   {"units": "1", "long_name": "1 for zona elements, 0 for ooplasm"})
        coords["zp_vertex_node"] = ("zp_vertex", S.mu_vertices.astype(float), {"units": "1", "long_name": "P2 node of each mu dof"})
        coords["op_vertex_node"] = ("op_vertex", S.p_vertices.astype(float), {"units": "1", "long_name": "P2 node of each p dof"})
    attrs = {
        "mesh_level": cm.level, "n_elements": int(cm.t.shape[1]), "n_dofs": int(S.n_dofs),
        "penalty_MPa_per_um": float(penalty), "n_steps": int(len(rec) - 1), "n_step_cuts": int(traj.n_cuts),
        "newton_iterations_per_step": float(its[1:].mean()) if len(rec) > 1 else 0.0,
        "wall_time_s": wall, "time_evaluate_s": traj.timings["evaluate"], "time_solve_s": traj.timings["solve"],
        "time_constitutive_s": timers["constitutive"], "time_assembly_s": timers["assembly"],
        "n_newton_iterations": int(its.sum()),
        "linear_solver": "SuperLU, scaled, no pivoting, METIS nested dissection (MMD(A^T+A) without pymetis); COLAMD fallback",
    }
    attrs.update(extra_attrs or {})
    return schema.run_dataset(model, case, protocol, cm.geometry, params, t_step, outputs, sample_rate=sample_rate,
                              delta_step=[r.delta for r in rec], status=traj.status, reason=traj.reason,
                              step_variables=step_vars, coords=coords, attrs=attrs)


def volume_overshoot(ds) -> float:
    """xi = (v_peak - v_end)/v_end of the ZP volume; peak at the end of the first ramp."""
    times = np.asarray(ds.attrs["protocol_times"])
    t_peak, t_end = float(times[1]), float(times[-1])
    v_peak = float(np.interp(t_peak, ds.step_time, ds.volume_zp_step))
    v_end = float(np.interp(t_end, ds.step_time, ds.volume_zp_step))
    return (v_peak - v_end) / v_end


def dissipated_work(ds) -> float:
    """Work F du over the whole history, µN µm = pJ (the hysteresis loop area for cycles)."""
    u = np.asarray(ds.delta_step) * ds.attrs["D_um"]
    F = np.asarray(ds.force_step)
    return float(np.sum(0.5 * (F[1:] + F[:-1]) * np.diff(u)))


def work_per_cycle(ds) -> list[float]:
    """Dissipated work (loop area, pJ) of each cycle: between successive returns to delta = 0."""
    times = np.asarray(ds.attrs["protocol_times"])
    dl = np.asarray(ds.attrs["protocol_delta"])
    zeros = times[dl == 0.0]
    t = np.asarray(ds.step_time)
    u = np.asarray(ds.delta_step) * ds.attrs["D_um"]
    F = np.asarray(ds.force_step)
    out = []
    for a, b in zip(zeros[:-1], zeros[1:]):
        sel = (t >= a - 1e-9) & (t <= b + 1e-9)
        if sel.sum() > 1 and t[sel][-1] >= b - 1e-9:
            out.append(float(np.sum(0.5 * (F[sel][1:] + F[sel][:-1]) * np.diff(u[sel]))))
    return out


@dataclasses.dataclass(frozen=True)
class Summary:
    peak_force: float
    final_force: float
    xi: float
    wall_time: float

    def line(self) -> str:
        return (f"peak force {self.peak_force:.4g} uN, final force {self.final_force:.4g} uN, "
                f"xi {100 * self.xi:+.2f} %, wall time {self.wall_time:.1f} s")


def summary(ds) -> Summary:
    return Summary(float(ds.force_step.max()), float(ds.force_step[-1]), volume_overshoot(ds), ds.attrs["wall_time_s"])
