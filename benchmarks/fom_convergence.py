"""FOM discretisation error of a solver setting against a reference converged in mesh and time.

Question: how far is a solver setting (mesh level, fibre sub-steps, step control) from the
converged answer, on every protocol and across the reference campaign's box, and what
does it cost?

Reference, per (point, case, protocol), built once and kept in
``benchmarks/fom_convergence/`` (one compact netCDF per curve, resumable: a curve already
there is not recomputed). The time and mesh errors are converged separately and added
(the fine mesh with bisected steps costs hours a curve on this machine):

1. time, on the default mesh (``--ref-substeps`` fibre sub-steps per step): the default
   step control's grid bisected ``--ref-first-bisection`` times and then twice more
   (``solver.bisected``; the sub-steps halve with the steps). The scheme is first order
   (the three levels' observed order is recorded), so 2 L_(k+1) - L_k removes the
   leading error; the two such extrapolations differ by three times the remaining error
   of the finer one, which is the reference (estimate recorded; goal below
   ``--ref-force-rtol`` of the peak force and ``--ref-zp-pp``);
2. mesh: the coarse, default and fine meshes on one step grid (the accurate
   integration's on the default mesh); the default -> fine change is added to the time
   reference, and divided by 2^p - 1 (p observed from the three meshes) it estimates
   the fine mesh's own error (recorded). With ``--ref-mesh fine`` step 1 runs on the fine
   mesh and nothing is added: where a sharp feature (a force drop of collapsing fibres)
   sits at slightly different times on the two meshes, their difference is a spurious
   spike (the soft large corner, docs/studies/2026-12-23-time-error-at-the-soft-corner.md).

Scoring: each setting runs the same curves; on the reference's 10 Hz grid it reports
max |dF| / F_peak (%), force RMS (uN), max |dV_ZP| (pp) and the CPU time of the run
(``time.process_time``, BLAS at one thread while marching).

    python benchmarks/fom_convergence.py reference                  # build / extend the reference
    python benchmarks/fom_convergence.py score --out benchmarks/fom_convergence.json
    python benchmarks/fom_convergence.py score --setting accurate-coarse --points table1
"""
from __future__ import annotations

import argparse
import datetime
import json
import logging
import time
from pathlib import Path

import numpy as np

from oomech import provenance

log = logging.getLogger("fom_convergence")
HERE = Path(__file__).resolve().parent
REF_DIR = HERE / "fom_convergence"
PART_DIR = REF_DIR / "partial"

#: Table 1 and points of the reference campaign's box (datasets/reference/gridded/spec.toml):
#: the fibres relax fastest at small nu, large c_fd and beta = -200 (X grows fastest), and
#: slowest at the opposite corner; the other two mix stiffness, permeability and geometry
POINTS = {
    "table1": {},
    "fast": {"nu": 1.1e6, "c_fd": 280.0, "beta": -200.0, "c0": 3.2e4, "c_f": 220.0, "k_ref": 3.3e-13},
    "slow": {"nu": 4.4e6, "c_fd": 70.0, "beta": -110.0, "c0": 8.0e3, "c_f": 60.0, "k_ref": 1.3e-12},
    "fast_soft_large": {"nu": 1.1e6, "c_fd": 280.0, "beta": -200.0, "c0": 8.0e3, "c_f": 60.0, "k_ref": 1.3e-12,
                        "D": 154.2, "t_zp": 12.85},
    "slow_stiff_small": {"nu": 4.4e6, "c_fd": 70.0, "beta": -110.0, "c0": 3.2e4, "c_f": 220.0, "k_ref": 3.3e-13,
                         "D": 131.2, "t_zp": 16.0},
}
CURVES = [("compression", "relaxation"), ("compression", "cyclic"), ("indentation", "relaxation"),
          ("indentation", "cyclic")]

#: the solver before FOM revision 3 (solver_table.FAST): the named settings below start
#: from it, so that they mean what they meant when they were scored
_OLD = {"viscous_scheme": "lagged", "viscous_substeps": 1, "viscous_stretch": "end", "max_delta_step": 0.02,
        "slow_factor": 1.0, "force_tol": 0, "volume_tol": 0, "force_rtol": 0}


def _implicit(mesh, substeps, ramp=None, tol=None, path=False, slow=None, rtol=None):
    """A named setting of the implicit fibre update: (mesh, solver table over _OLD) with
    ``substeps`` fibre sub-steps, the ramp cap ``ramp`` (None: _OLD's), the local-error
    tolerances ``tol`` = (uN, V/V0) (None: off), the sub-steps along the stretch path and
    the ramp cap's factor ``slow`` on slow moving segments (None: 1, every segment alike)
    and the force tolerance's bound ``rtol`` relative to the peak force (None: off)."""
    tab = {"viscous_scheme": "implicit", "viscous_substeps": substeps}
    if slow is not None:
        tab["slow_factor"] = slow
    if rtol is not None:
        tab["force_rtol"] = rtol
    if path:
        tab["viscous_stretch"] = "path"
    if ramp is not None:
        tab["max_delta_step"] = ramp
    if tol is not None:
        tab["force_tol"], tab["volume_tol"] = tol
    return mesh, _OLD | tab


_TOL05 = (0.5, 5e-4)
#: named solver settings: (mesh, solver table); "defaults" is simulate() with no solver flags
#: (since FOM revision 5 the graded-layers mesh, 2 implicit fibre sub-steps along the path,
#: ramp steps of delta 0.0025, doubled on slow moving segments, and the local-error control
#: at 0.5 uN (at most 2 % of the peak force) / 2.5e-4: the same as
#: "implicit2-path-ramp0.0025-slow2-tol0.5r0.02v2.5e-4-graded-layers";
#: revision 4's are "implicit2-path-ramp0.0025-tol0.5-graded-layers", revision 3's
#: "implicit2-path-ramp0.005-tol0.5-graded")
SETTINGS = {
    "defaults": (None, None),
    "default-coarse": ("coarse", _OLD | {"viscous_substeps": 1}),
    "accurate-coarse": ("coarse", _OLD | {"viscous_substeps": 8, "force_tol": 0.5, "volume_tol": 5e-4}),
    "default-default": ("default", _OLD | {"viscous_substeps": 1}),
    "accurate-default": ("default", _OLD | {"viscous_substeps": 8, "force_tol": 0.5, "volume_tol": 5e-4}),
    "implicit-coarse": _implicit("coarse", 1),
    "implicit-default": _implicit("default", 1),
    "implicit2-tol0.5-default": _implicit("default", 2, tol=_TOL05),
    "implicit2-tol0.2-default": _implicit("default", 2, tol=(0.2, 2e-4)),
    # finer ramp steps with the error control (benchmarks/studies/ramp_steps/ramp_steps.py: 1.06 % on the coarse mesh's time)
    "implicit2-ramp0.005-tol0.5-default": _implicit("default", 2, 0.005, _TOL05),
    # the same integration on the mesh graded towards the equator (docs/studies/2026-12-22-mesh-grading.md)
    "implicit2-ramp0.005-tol0.5-graded": _implicit("graded", 2, 0.005, _TOL05),
    # ramp steps halved: the slow corner's compression cycle and the soft large corner are
    # first order in the ramp step (docs/studies/2026-12-23-time-error-at-the-soft-corner.md)
    "implicit2-ramp0.0025-tol0.5-graded": _implicit("graded", 2, 0.0025, _TOL05),
    # fibre sub-steps along the step's stretch path (tolerances.viscous_stretch = "path",
    # benchmarks/studies/fibre_path/fibre_path.py): the ramp's error falls with the sub-steps
    "implicit2-path-ramp0.005-tol0.5-graded": _implicit("graded", 2, 0.005, _TOL05, path=True),
    # the defaults' integration on the default and the fine mesh: how much of a curve's
    # miss is the graded mesh's
    "implicit2-path-ramp0.005-tol0.5-default": _implicit("default", 2, 0.005, _TOL05, path=True),
    "implicit2-path-ramp0.005-tol0.5-fine": _implicit("fine", 2, 0.005, _TOL05, path=True),
    # a tighter local force error at the soft corner, whose peak force (23 uN) makes 0.5 uN large
    "implicit2-path-ramp0.005-tol0.1-graded": _implicit("graded", 2, 0.005, (0.1, 1e-4), path=True),
    # the defaults of FOM revision 4, by name (solver_table.REVISION4)
    "implicit2-path-ramp0.0025-tol0.5-graded-layers": _implicit("graded-layers", 2, 0.0025, _TOL05, path=True),
    # revision 3's ramp steps on revision 4's mesh: do the slow cyclic legs (0.2 um/s) need
    # the halved steps that the fast relaxation ramps (5.25 um/s) do?
    "implicit2-path-ramp0.005-tol0.5-graded-layers": _implicit("graded-layers", 2, 0.005, _TOL05, path=True),
    # the defaults of FOM revision 5, by name: the above with the volume tolerance halved
    # (the soft large corner's indentation hold is volume-controlled,
    # docs/studies/2026-12-25-slow-legs-and-small-forces.md)
    "implicit2-path-ramp0.0025-slow2-tol0.5r0.02v2.5e-4-graded-layers": _implicit(
        "graded-layers", 2, 0.0025, (0.5, 2.5e-4), path=True, slow=2.0, rtol=0.02),
    # revision 4's with the cap doubled on the slow legs only (its relaxations are revision 4's runs)
    "implicit2-path-ramp0.0025-slow2-tol0.5-graded-layers": _implicit("graded-layers", 2, 0.0025, _TOL05, path=True,
                                                                      slow=2.0),
    # revision 4's with the cap doubled on the slow legs and the force tolerance at most 2 %
    # of the peak force
    "implicit2-path-ramp0.0025-slow2-tol0.5r0.02-graded-layers": _implicit("graded-layers", 2, 0.0025, _TOL05,
                                                                           path=True, slow=2.0, rtol=0.02),
    "implicit4-path-ramp0.005-tol0.5-graded": _implicit("graded", 4, 0.005, _TOL05, path=True),
    # ramp steps doubled back with the path sub-steps (fewer steps: the ramp cap sets most of them)
    "implicit2-path-ramp0.01-tol0.5-graded": _implicit("graded", 2, 0.01, _TOL05, path=True),
    "implicit4-path-ramp0.01-tol0.5-graded": _implicit("graded", 4, 0.01, _TOL05, path=True),
    "implicit2-ramp0.01-tol0.5-graded": _implicit("graded", 2, 0.01, _TOL05),
    "implicit2-tol0.5-graded": _implicit("graded", 2, tol=_TOL05),
    "implicit1-ramp0.005-tol0.5-default": _implicit("default", 1, 0.005, _TOL05),
    "implicit1-ramp0.0025-default": _implicit("default", 1, 0.0025),
}

#: settings whose FOM steps lie on a fixed grid (datasets.grid rules, as a campaign's
#: [steps] table): the defaults' integration without the adaptive control, whose step
#: sequence moves with the parameters (benchmarks/step_jitter.py)
STEP_RULES = {
    "defaults-grid120": {"rate": 0.15, "min_points": 120, "hold_points": 60, "hold_first": 0.05, "move_first": 0.05},
    "defaults-grid120h80": {"rate": 0.15, "min_points": 120, "hold_points": 80, "hold_first": 0.05, "move_first": 0.05},
    "defaults-grid240h80": {"rate": 0.15, "min_points": 240, "hold_points": 80, "hold_first": 0.05, "move_first": 0.05},
}
# the ramp grid doubled on the mesh with graded's ZP layers doubled: the soft large
# corner's needs (docs/studies/2026-12-24-soft-corner-fine-reference.md)
STEP_RULES["grid240h80-graded-layers"] = STEP_RULES["defaults-grid240h80"]
#: the mesh of a STEP_RULES setting where it is not the defaults'
STEP_MESH = {"grid240h80-graded-layers": "graded-layers"}
# half the intervals on the slow moving segments (the cyclic legs, |d delta / dt| below
# 0.005 /s; datasets.grid.GridRule.slow_rate): on the ramp and hold the same step times as
# grid240h80 (tests/test_grid.py), on the cycles 120 a leg (benchmarks/studies/ramp_cap_by_rate/)
STEP_RULES["grid240s120h80-graded-layers"] = STEP_RULES["defaults-grid240h80"] | {"slow_rate": 0.005,
                                                                                 "slow_points": 120}
STEP_MESH["grid240s120h80-graded-layers"] = "graded-layers"
# tried, not kept (docs/studies/2026-12-25-step-grid-ends.md): half the ramp intervals,
# graded down to 0.01 s at the ramp's end (growth 1.2 away from it), and 120 hold intervals
# from 0.01 s; the cycles' legs graded the same way at their ends. The soft large corner's
# compression ramp needs its 240 (1.58 % of the peak force at 120)
STEP_RULES["grid120l01s120h120f01-graded-layers"] = STEP_RULES["grid240s120h80-graded-layers"] | {
    "min_points": 120, "move_last": 0.01, "last_growth": 1.2, "hold_points": 120, "hold_first": 0.01}
STEP_MESH["grid120l01s120h120f01-graded-layers"] = "graded-layers"
for _name in STEP_RULES:
    SETTINGS[_name] = (STEP_MESH.get(_name), None)


def _grid_steps(name, case, protocol, point):
    """The step times of a STEP_RULES setting on the protocol of ``point``'s specimen."""
    from oomech.datasets import grid
    from oomech.fom import protocol as protocol_mod
    prot = protocol_mod.named(protocol, _split(point)[1].D)
    return grid.times(prot, grid.unit_nodes(prot, grid.GridRule(**STEP_RULES[name])))


def _split(point: dict):
    from oomech.fom import mesh as mesh_mod
    v = dict(point)
    geo = mesh_mod.Geometry(v.pop("D", 142.71), v.pop("t_zp", 14.43))
    return v, geo


def _run(case, protocol, point, mesh=None, solver=None, step_times=None, max_wall=3600.0):
    from oomech.fom.parameters import Parameters
    from oomech.fom.simulate import simulate
    params, geo = _split(point)
    kw = {} if mesh is None else {"mesh": mesh}
    t0 = time.process_time()
    ds = simulate(case, protocol, Parameters(params), geometry=geo, solver=solver, step_times=step_times,
                  max_wall=max_wall, **kw)
    cpu = time.process_time() - t0
    if ds.attrs["status"] != "ok":
        raise RuntimeError(f"{case} {protocol} {point}: {ds.attrs.get('reason')}")
    return ds, cpu


def _curves(ds):
    return ds.time.values, ds.force.values, ds.volume_zp.values, ds.volume_op.values


def _diff(a, b):
    """(max |dF| / F_peak in %, force RMS uN, max |dV_ZP| pp) of curves a against b on b's times."""
    t, Fb, Vb = b[0], b[1], b[2]
    Fa = np.interp(t, a[0], a[1])
    Va = np.interp(t, a[0], a[2])
    peak = float(np.max(np.abs(Fb)))
    dF = Fa - Fb
    return {"force_error_max_pct": float(100 * np.max(np.abs(dF)) / peak),
            "force_error_rms_uN": float(np.sqrt(np.mean(dF ** 2))),
            "volume_zp_error_max_pp": float(100 * np.max(np.abs(Va - Vb)))}


def _stage(tag, case, protocol, point, mesh, solver, step_times=None):
    """One run of a reference build, as (curves, step times, CPU s), kept in
    ``REF_DIR/partial/<tag>.npz`` so that a stopped build resumes at the run it reached (a
    file made with other settings or steps is recomputed). No wall-time limit: the fine
    mesh's runs take hours here."""
    import hashlib

    from oomech import tolerances
    key = json.dumps({"mesh": mesh, "solver": solver, "stretch": tolerances.get().viscous_stretch,
                      "scheme": tolerances.get().viscous_scheme,
                      "steps": None if step_times is None else hashlib.sha256(np.asarray(step_times, float).tobytes())
                      .hexdigest()}, sort_keys=True)
    path = PART_DIR / f"{tag}.npz"
    if path.exists():
        with np.load(path, allow_pickle=False) as z:
            if str(z["key"]) == key:
                log.info("%s: kept from an earlier build", path.name)
                return (z["t"], z["F"], z["V"], z["Vop"]), z["steps"], float(z["cpu"])
    ds, cpu = _run(case, protocol, point, mesh=mesh, solver=solver, step_times=step_times, max_wall=None)
    c = _curves(ds)
    PART_DIR.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, key=key, t=c[0], F=c[1], V=c[2], Vop=c[3], steps=ds.step_time.values, cpu=cpu)
    tmp.replace(path)
    return c, ds.step_time.values, cpu


def _ref_path(point, case, protocol) -> Path:
    return REF_DIR / f"{point}_{case}_{protocol}.nc"


def build_reference(point: str, case: str, protocol: str, a) -> Path:
    """The converged curve of one (point, case, protocol); see the module docstring."""
    import xarray as xr

    from oomech import io, tolerances
    from oomech.fom.solver import ACCURATE, bisected, observed_order
    path = _ref_path(point, case, protocol)
    if path.exists() and point not in a.ref_replace.split(","):
        log.info("%s: kept", path.name)
        return path
    pt = POINTS[point]
    m = a.ref_substeps
    mesh = a.ref_mesh
    name = f"{point} {case} {protocol}"
    cpu = {}
    # 1. time, on one mesh: the default step control's grid bisected k, k+1, k+2 times
    # (first order: the differences halve), Richardson-extrapolated twice
    log.info("%s: base grid on the %s mesh (default step control, %d fibre sub-steps, %s stretch)", name, mesh, m,
             tolerances.get().viscous_stretch)
    # the base grid: the step control before FOM revision 3 (ramp steps of delta 0.02, no
    # local-error control), as for the references built before it
    base = {"viscous_substeps": m, "max_delta_step": 0.02, "force_tol": 0, "volume_tol": 0}
    tag = f"{point}_{case}_{protocol}"
    _, st, cpu["base"] = _stage(f"{tag}_base", case, protocol, pt, mesh, base)
    steps = st[1:]
    for _ in range(a.ref_first_bisection):
        steps = bisected(steps)
    levels = []
    for k in range(3):
        log.info("%s: level %d (%d steps)", name, k, steps.size)
        cur, _, cpu[f"level_{k}"] = _stage(f"{tag}_level{k}", case, protocol, pt, mesh, {"viscous_substeps": m},
                                           steps)
        levels.append((cur, steps))
        steps = bisected(steps)
    L = [lv[0] for lv in levels]
    tq = L[2][0]
    on = lambda cur, i: np.interp(tq, cur[0], cur[i])        # noqa: E731
    ext = [tuple([tq] + [2.0 * on(L[j + 1], i) - on(L[j], i) for i in (1, 2, 3)]) for j in (0, 1)]
    order = {q: observed_order(on(L[0], i), on(L[1], i), on(L[2], i)) for q, i in (("force", 1), ("volume_zp", 2))}
    # error of the twice-extrapolated curve (second order: a third of the two extrapolations' difference)
    est = {k: v / 3.0 for k, v in _diff(ext[0], ext[1]).items()}
    est_first = _diff(L[1], L[2])             # first-order estimate of the finest level's error
    log.info("%s: observed order %s; error estimate of the reference %s (finest level %s)", name, order, est, est_first)
    t, F, V, Vop = ext[1]
    # 2. mesh: coarse, default and fine on one step grid (the accurate integration's, on
    # the default mesh), the default -> fine change added to the time reference
    acc = dict(ACCURATE) | {"max_delta_step": 0.02}
    log.info("%s: mesh correction, default mesh on the accurate integration", name)
    d, st, cpu["mesh_default"] = _stage(f"{tag}_mesh_default", case, protocol, pt, "default", acc)
    grid_a = st[1:]
    sub = {"viscous_substeps": acc["viscous_substeps"]}
    log.info("%s: mesh correction, fine mesh on the same %d steps", name, grid_a.size)
    f, _, cpu["mesh_fine"] = _stage(f"{tag}_mesh_fine", case, protocol, pt, "fine", sub, grid_a)
    c, _, cpu["mesh_coarse"] = _stage(f"{tag}_mesh_coarse", case, protocol, pt, "coarse", sub, grid_a)
    on_t = lambda cur, i: np.interp(t, cur[0], cur[i])        # noqa: E731
    if mesh == "default":
        dF, dV, dVop = (on_t(f, i) - on_t(d, i) for i in (1, 2, 3))
        F, V, Vop = F + dF, V + dV, Vop + dVop
    p_obs = {q: observed_order(on_t(c, i), on_t(d, i), on_t(f, i)) for q, i in (("force", 1), ("volume_zp", 2))}
    p = min([v for v in p_obs.values() if np.isfinite(v)] or [2.0])
    mesh_diff = _diff(d, f)
    meta = {"point": point, "params": json.dumps(pt), "case": case, "protocol": protocol,
            "recipe": "default mesh: Richardson extrapolation of three bisected step grids; "
                      "+ (fine - default) on the accurate integration's step grid" if mesh == "default" else
                      f"{mesh} mesh: Richardson extrapolation of three bisected step grids (no mesh correction; the "
                      "mesh error estimate is from coarse, default and fine on the accurate integration's grid)",
            "mesh": mesh, "viscous_substeps": m, "viscous_scheme": tolerances.get().viscous_scheme,
            "viscous_stretch": tolerances.get().viscous_stretch,
            "steps": json.dumps([int(lv[1].size) for lv in levels]), "mesh_steps": int(grid_a.size),
            "cpu_s": float(sum(cpu.values())), "cpu_parts_s": json.dumps(cpu),
            "time_observed_order": json.dumps(order), "time_error_estimate": json.dumps(est),
            "time_error_estimate_finest_level": json.dumps(est_first),
            "converged_in_time": int(est["force_error_max_pct"] < 100 * a.ref_force_rtol
                                     and est["volume_zp_error_max_pp"] < a.ref_zp_pp),
            "mesh_difference_default_to_fine": json.dumps(mesh_diff),
            "mesh_difference_coarse_to_default": json.dumps(_diff(c, d)),
            "mesh_observed_order": json.dumps(p_obs),
            "mesh_error_estimate": json.dumps({k: v / (2 ** p - 1) for k, v in mesh_diff.items()}),
            "command": "python benchmarks/fom_convergence.py reference", "date": datetime.date.today().isoformat()}
    out = xr.Dataset({"force": ("time", F, {"units": "uN", "long_name": "reaction force"}),
                      "volume_zp": ("time", V, {"units": "1", "long_name": "ZP V/V0"}),
                      "volume_op": ("time", Vop, {"units": "1", "long_name": "OP V/V0"})},
                     coords={"time": ("time", t, {"units": "s", "long_name": "time"})}, attrs=meta)
    enc = {v: {"zlib": True, "complevel": 6} for v in ("force", "volume_zp", "volume_op")}
    io.write_netcdf(out, path, encoding=enc)
    for part in PART_DIR.glob(f"{tag}_*.npz"):          # the curve is done: its runs are not needed
        part.unlink()
    log.info("%s: written (%.0f s CPU)", path.name, meta["cpu_s"])
    return path


def load_reference(point, case, protocol):
    import xarray as xr
    path = _ref_path(point, case, protocol)
    if not path.exists():
        return None
    with xr.open_dataset(path) as d:
        d = d.load()
    return (d.time.values, d.force.values, d.volume_zp.values, d.volume_op.values), dict(d.attrs)


def _selected(a):
    points = list(POINTS) if a.points == "all" else a.points.split(",")
    curves = CURVES if a.curves == "all" else [tuple(c.split(":")) for c in a.curves.split(",")]
    return points, curves


def cmd_reference(a):
    from oomech import tolerances
    points, curves = _selected(a)
    REF_DIR.mkdir(exist_ok=True)
    with tolerances.override(viscous_scheme="implicit", viscous_stretch=a.ref_stretch):   # the more accurate update
        for point in points:
            for case, protocol in curves:
                build_reference(point, case, protocol, a)


def cmd_score(a):
    points, curves = _selected(a)
    names = list(SETTINGS) if a.setting == "all" else a.setting.split(",")
    out = {"question": __doc__.splitlines()[0],
           "limits": {"force_error_max_pct": 1.0, "volume_zp_error_max_pp": 0.3}, "settings": {}}
    for name in names:
        mesh, tab = SETTINGS[name]
        rows = {}
        for point in points:
            for case, protocol in curves:
                ref = load_reference(point, case, protocol)
                if ref is None:
                    log.warning("no reference for %s %s %s (run 'reference' first)", point, case, protocol)
                    continue
                steps = _grid_steps(name, case, protocol, POINTS[point]) if name in STEP_RULES else None
                ds, cpu = _run(case, protocol, POINTS[point], mesh=mesh, solver=tab, step_times=steps)
                r = _diff(_curves(ds), ref[0]) | {"cpu_s": cpu, "steps": int(ds.step_time.size - 1),
                                                  "newton_iterations_per_step": float(ds.attrs["newton_iterations_per_step"])}
                r["within_limits"] = bool(r["force_error_max_pct"] <= 1.0 and r["volume_zp_error_max_pp"] <= 0.3)
                rows[f"{point}/{case}_{protocol}"] = r
                log.info("%s %s/%s_%s: %s", name, point, case, protocol, r)
        if rows:
            out["settings"][name] = {"mesh": mesh, "solver": tab, "curves": rows} | (
                {"steps": STEP_RULES[name]} if name in STEP_RULES else {})
    if a.merge and Path(a.out).is_file():
        # curves scored earlier (other references, other runs) are kept where this run has none
        scored = set(out["settings"])
        old = json.loads(Path(a.out).read_text())
        for name, s in old.get("settings", {}).items():
            new = out["settings"].setdefault(name, {"mesh": s["mesh"], "solver": s["solver"], "curves": {}})
            new["curves"] = s["curves"] | new["curves"]
        was = old.get("commit") or (old.get("provenance") or {}).get("commit") or "?"   # older files: top-level
        out["merged_from"] = sorted(set(old.get("merged_from", [was])) | {was})
        # the commands whose curves a merged file holds, by setting, this run's added
        runs = dict(old.get("merged_runs", {}))
        for name in sorted(scored):
            runs[name] = list(runs.get(name, [])) + [provenance.command()]
        out["merged_runs"] = runs
    for s in out["settings"].values():
        rows = s["curves"]
        s.update({"force_error_max_pct": max(r["force_error_max_pct"] for r in rows.values()),
                  "volume_zp_error_max_pp": max(r["volume_zp_error_max_pp"] for r in rows.values()),
                  "cpu_s": sum(r["cpu_s"] for r in rows.values()),
                  "all_within_limits": all(r["within_limits"] for r in rows.values())})
    refs = {}
    for point in POINTS:                      # every reference there is (a merged file spans runs)
        for case, protocol in CURVES:
            ref = load_reference(point, case, protocol)
            if ref is not None:
                at = ref[1]
                refs[f"{point}/{case}_{protocol}"] = {
                    "steps": json.loads(at["steps"]), "time_observed_order": json.loads(at["time_observed_order"]),
                    "converged_in_time": bool(at["converged_in_time"]),
                    "time_error_estimate": json.loads(at["time_error_estimate"]),
                    "mesh_error_estimate": json.loads(at["mesh_error_estimate"])}
    out["reference"] = refs
    base = out["settings"].get(a.baseline)
    if base:
        # the ratio of CPU times over the curves both settings ran
        for s in out["settings"].values():
            common = sorted(set(s["curves"]) & set(base["curves"]))
            s["cpu_ratio_to_" + a.baseline] = (sum(s["curves"][c]["cpu_s"] for c in common)
                                               / sum(base["curves"][c]["cpu_s"] for c in common)) if common else None
            s["cpu_ratio_curves"] = len(common)
    provenance.write(out, a.out)
    log.info("wrote %s", a.out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("reference", "score"):
        p = sub.add_parser(name)
        p.add_argument("--points", default="all", help=f"comma-separated of {', '.join(POINTS)} (default all)")
        p.add_argument("--curves", default="all", help="comma-separated case:protocol (default all four)")
        if name == "reference":
            p.add_argument("--ref-substeps", type=int, default=2, help="fibre sub-steps per step")
            p.add_argument("--ref-first-bisection", type=int, default=2,
                           help="bisections of the default step grid before the first level")
            p.add_argument("--ref-force-rtol", type=float, default=1e-3)
            p.add_argument("--ref-zp-pp", type=float, default=0.03)
            p.add_argument("--ref-mesh", default="default",
                           help="mesh of the time levels: default (+ the fine mesh's difference added) or fine "
                                "(nothing added: a sharp feature that moves with the mesh is not blurred)")
            p.add_argument("--ref-stretch", default="end", choices=("end", "path"),
                           help="fibre sub-steps at the step's end stretch or along its path (tolerances.viscous_stretch)")
            p.add_argument("--ref-replace", default="", help="comma-separated points whose references are rebuilt")
        else:
            p.add_argument("--setting", default="all", help=f"comma-separated of {', '.join(SETTINGS)} (default all)")
            p.add_argument("--baseline", default="accurate-coarse")
            p.add_argument("--out", default=str(HERE / "fom_convergence.json"))
            p.add_argument("--merge", action="store_true",
                           help="keep the curves of an existing --out file that this run does not score")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    logging.getLogger("skfem").setLevel(logging.WARNING)
    {"reference": cmd_reference, "score": cmd_score}[a.cmd](a)


if __name__ == "__main__":
    main()
