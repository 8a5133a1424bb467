"""Verification checks of the full-order model (MODEL.md §8, issue "FOM" item 5).

Every check is a free function returning a :class:`Check` with the measured value, the
limit it must meet and whether it passed, so a wrong implementation fails it. Sizes are
arguments: the test suite runs small ones, ``oomech verify`` the full ones.
"""
from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np

from oomech import schema
from oomech.fom import analytic, postprocess, solver, spaces
from oomech.fom import mesh as mesh_mod
from oomech.fom import protocol as protocol_mod
from oomech.fom.parameters import Parameters
from oomech.fom.simulate import dissipated_work, relaxation_problem, simulate, volume_overshoot
from oomech.fom.solver import ACCURATE, Stepping, bisected, observed_order, richardson_factor

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Check:
    name: str
    value: float
    limit: float
    passed: bool
    description: str
    details: dict = dataclasses.field(default_factory=dict)

    def as_dict(self):
        return dataclasses.asdict(self)


def _check(name, value, limit, description, details=None, smaller=True):
    ok = bool(value <= limit) if smaller else bool(value >= limit)
    return Check(name, float(value), float(limit), ok, description, details or {})


def elastic_isotropic(params: Parameters | None = None, match_ooplasm=False) -> Parameters:
    """Fibres off, elastic (nu = inf), linear permeability; optionally the ooplasm given
    the same small-strain moduli, which makes the cell a homogeneous sphere."""
    p = (params or Parameters()).replace(c_f=0.0, c_fd=0.0, nu=math.inf, alpha1=0.0, alpha2=0.0)
    if match_ooplasm:
        m = analytic.linearised_zp_moduli(p)
        p = p.replace(c_op=m["mu"], kappa_op=m["K"])
    return p


# ---------------------------------------------------------------------------- analytic
def terzaghi(nz=16, steps_per_ramp=20, strain=1e-3, limit=0.03, k_ratio=1.0, stepping=None) -> Check:
    """Linear biphasic confined compression (ramp then hold) vs the series solution.
    ``k_ratio`` scales the conductivity along the column axis (the through-thickness
    direction of the anisotropic-permeability effect), so c_v scales with it.
    ``stepping(t_ramp, tau)`` (optional) makes the step control instead of the fixed
    schedule of ``steps_per_ramp`` steps per ramp with growth 1.1."""
    params = elastic_isotropic().replace(kappa_op=1e12, k_ratio=k_ratio)
    m = analytic.linearised_zp_moduli(params)
    H, a = 14.43, 10.0
    H_A = m["H_A"] * 1e-6
    c_v = H_A * params["k_ref"] * k_ratio * 1e18
    tau = H**2 / c_v
    t_ramp, t_end = 0.2 * tau, 2.0 * tau
    prot = protocol_mod.Protocol("terzaghi", np.array([0.0, t_ramp, t_end]), np.array([0.0, strain, strain]))
    st = Stepping(max_delta_step=strain / steps_per_ramp, slow_factor=1.0, dt_hold_initial=t_ramp / steps_per_ramp,
                  dt_max=2 * tau / steps_per_ramp, growth=1.1) if stepping is None else stepping(t_ramp, tau)
    ds = simulate("column", prot, params, mesh=mesh_mod.column(radius=a, height=H, nz=nz), stepping=st, penalty=1e3)
    t, F = ds.step_time.values, ds.force_step.values
    Fa = analytic.confined_compression_stress(t, H, c_v, H_A, strain * H / t_ramp, t_ramp) * np.pi * a**2
    err = float(np.max(np.abs(F - Fa)) / np.max(Fa))
    return _check("terzaghi", err, limit, "confined compression: max |F - F_series| / F_peak",
                  {"nz": nz, "steps_per_ramp": steps_per_ramp, "tau_s": tau, "F_peak_fe": float(F.max()),
                   "F_peak_series": float(Fa.max()), "F_end_fe": float(F[-1]), "F_end_series": float(Fa[-1]),
                   "status": ds.attrs["status"], "steps": int(ds.step_time.size - 1)})


def hertz(level="coarse", delta=0.01, limit=0.1) -> Check:
    """Small-delta plate compression of a homogeneous elastic sphere vs Hertz."""
    params = elastic_isotropic(match_ooplasm=True)
    m = analytic.linearised_zp_moduli(params)
    prot = protocol_mod.Protocol("hertz", np.array([0.0, 20.0]), np.array([0.0, delta]))
    ds = simulate("compression", prot, params, mesh=level)
    D = ds.attrs["D_um"]
    d = ds.delta_step.values * D / 2
    F = ds.force_step.values
    Fh = analytic.hertz_force(m["E"] * 1e-6, m["nu"], D / 2, d)
    sel = d > 0.25 * d.max()
    ratio = F[sel] / Fh[sel]
    exponent = float(np.polyfit(np.log(d[sel]), np.log(F[sel]), 1)[0])
    # F/F_H - 1 grows with the approach (finite strain and sphere size): extrapolate to d -> 0
    c = np.polyfit(d[sel], ratio - 1.0, 1)
    return _check("hertz", abs(ratio[-1] - 1.0), limit, "plate on homogeneous sphere: |F/F_Hertz - 1| at the largest delta",
                  {"level": level, "delta": delta, "ratio_end": float(ratio[-1]), "exponent": exponent,
                   "ratio_extrapolated_to_zero": float(1.0 + c[1]), "status": ds.attrs["status"]})


# ---------------------------------------------------------------------------- a relaxation run
def relaxation_checks(ds) -> list[Check]:
    t_ramp = float(ds.attrs["protocol_times"][1])
    V0 = float(ds.volume_zp_abs_step[0])
    dV = V0 - ds.volume_zp_abs_step.values
    bal = float(np.max(np.abs(dV - ds.outflow_zp_step.values)) / max(np.max(np.abs(dV)), 1e-300))
    op = float(np.max(np.abs(ds.volume_op_step.values - 1.0)))
    F = lambda t: float(np.interp(t, ds.step_time, ds.force_step))   # noqa: E731
    peak = F(t_ramp)
    extra = []
    if "p" in ds:
        k = int(np.argmin(np.abs(ds.step_time.values - t_ramp)))
        p = ds.p.values[k]
        extra.append(_check("op_pressure_smooth", float(np.std(p) / abs(np.mean(p))), 1e-2,
                            "std/|mean| of the OP pressure at the end of the ramp (no checkerboard)",
                            {"mean_pressure_MPa": float(np.mean(p))}))
    return extra + [
        _check("fluid_balance", bal, 1e-3, "|ZP volume change - integrated outflow| / max volume change"),
        _check("op_volume", op, 1e-4, "max |V_OP/V0 - 1| (locking-free mixed OP)"),
        _check("fast_then_slow_decay", F(t_ramp + 10) / peak, 0.8, "F(ramp + 10 s) / F_peak (fast drop)",
               {"decay_150_300_uN": F(t_ramp + 150) - F(t_ramp + 300)}),
        _check("no_steady_state", F(t_ramp + 150) - F(t_ramp + 300), 0.0, "F(150 s) - F(300 s) into the hold, uN (> 0)",
               smaller=False),
        _check("xi_negative", volume_overshoot(ds), 0.0, "ZP volume overshoot xi (trend inversion, paper -4.03 +- 4.23 %)"),
    ]


def observables(ds) -> dict:
    t_ramp = float(ds.attrs["protocol_times"][1])
    g = lambda v, t: float(np.interp(t, ds.step_time, ds[v]))   # noqa: E731
    return {"peak_force_uN": g("force_step", t_ramp), "relaxed_force_uN": float(ds.force_step[-1]),
            "volume_zp_end_of_ramp": g("volume_zp_step", t_ramp), "volume_zp_end_of_hold": float(ds.volume_zp_step[-1])}


def convergence(name, runs: dict, limit=0.02) -> list[Check]:
    """Relative differences between the last two of three successive refinements and the
    observed rate p = log2(|q1 - q2| / |q2 - q3|) (refinement ratio 2)."""
    keys = list(runs)
    obs = {k: observables(runs[k]) for k in keys}
    out = []
    for q in obs[keys[0]]:
        v = [obs[k][q] for k in keys]
        rel = abs(v[-2] - v[-1]) / abs(v[-1])
        rate = math.log2(abs(v[0] - v[1]) / abs(v[1] - v[2])) if len(v) == 3 and abs(v[1] - v[2]) > 0 else float("nan")
        out.append(_check(f"{name}:{q}", rel, limit, f"{name} convergence of {q}: |{keys[-2]} - {keys[-1]}| / |{keys[-1]}|",
                          {"values": dict(zip(keys, v)), "observed_rate": rate}))
    return out


def time_error(runs: dict, force_limit=0.02, volume_limit_pp=0.3, name="time_error",
               what="the default steps") -> list[Check]:
    """The time-discretisation error of the first of three runs whose steps halve
    (dict order), over the whole curves on the 10 Hz grid: the observed order p from the
    force differences and the Richardson estimate (y1 - y2) 2^p / (2^p - 1); max |error|
    of the force over the peak force, and of the ZP volume in percentage points."""
    r1, r2, r4 = runs.values()
    t = r1.time.values

    def on(ds, v):
        return np.interp(t, ds.time.values, ds[v].values)
    F = [on(r, "force") for r in (r1, r2, r4)]
    p = observed_order(*F)
    fac = richardson_factor(p) if np.isfinite(p) else float("nan")
    eF = fac * (F[0] - F[1])
    V = [on(r, "volume_zp") for r in (r1, r2)]
    eV = 100 * fac * (V[0] - V[1])
    k = int(np.nanargmax(np.abs(eF))) if np.all(np.isfinite(eF)) else 0
    details = {"observed_order": p, "steps": [int(r.step_time.size - 1) for r in (r1, r2, r4)],
               "force_error_rms_uN": float(np.sqrt(np.mean(eF ** 2))), "force_error_max_uN": float(np.max(np.abs(eF))),
               "time_of_force_error_max_s": float(t[k]), "volume_zp_error_max_pp": float(np.max(np.abs(eV)))}
    peak = float(np.max(np.abs(F[2])))
    return [_check(f"{name}:force", float(np.max(np.abs(eF))) / peak, force_limit,
                   f"time-discretisation error of {what}: max |F - F_exact| / F_peak (Richardson)", details),
            _check(f"{name}:volume_zp_pp", float(np.max(np.abs(eV))), volume_limit_pp,
                   f"time-discretisation error of {what}: max |V_ZP - V_exact| (pp, Richardson)", details)]


def newton_residuals(level="coarse") -> Check:
    """Residual sequence of one ramp step; the observed order of the last iterations."""
    P = relaxation_problem(level)
    # up the ramp to t = 3 s in steps of 0.25 s (from rest, a 1 s step at t = 0.5 s does not
    # converge on the default mesh), then the 1 s step whose residuals are looked at
    st = solver.advance(P, P.initial_state(), tuple(np.arange(0.25, 3.01, 0.25)))
    r = solver.newton(P, st, 4.0)
    res = [h[0] for h in r.history]
    # observed order p = log(r_k+1/r_k) / log(r_k/r_k-1) from the last three residuals above
    # the round-off floor (1e-13 of the first), where the asymptotic rate shows
    floor = 1e-13 * res[0]
    above = [i for i in range(2, len(res)) if res[i] > floor]
    if above:
        k = above[-1]
        order = math.log(res[k] / res[k - 1]) / math.log(res[k - 1] / res[k - 2])
    else:
        order = float("nan")
    return _check("newton_order", order, 1.6, "observed order of Newton's last iterations (2 = quadratic)",
                  {"residuals_uN": res, "converged": r.converged}, smaller=False)


def paper_facts(comp, ind, cyc) -> list[Check]:
    """Compression vs indentation relaxation and cyclic compression, beside the paper."""
    xi_c, xi_i = volume_overshoot(comp), volume_overshoot(ind)
    W = dissipated_work(cyc)
    dv_c = 1 - float(comp.volume_zp_step.min())
    dv_i = 1 - float(ind.volume_zp_step.min())
    return [
        _check("indentation_softer", float(ind.force_step.max()) / float(comp.force_step.max()), 1.0,
               "peak force indentation / compression (< 1)"),
        _check("indentation_less_volume_change", dv_i / dv_c, 1.0, "max ZP volume loss indentation / compression (< 1)"),
        _check("cyclic_dissipation", W, 0.0, "dissipated work in the compression cycle, pJ (> 0)", smaller=False),
        _check("xi_values", max(xi_c, xi_i), 0.0, "xi_comp and xi_ind (paper -4.03 +- 4.23 % and -2.83 +- 3.11 %)",
               {"xi_comp": xi_c, "xi_ind": xi_i}),
    ]


def scan_line_check(ds_fields) -> Check:
    """The radial inner zone (theta_def < 45 deg along the equatorial scan line) shrinks."""
    a = ds_fields.attrs
    cm = mesh_mod.build(a["case"], mesh_mod.Geometry(float(a["D_um"]), float(a["t_zp_um"])), a["mesh_level"])
    S = spaces.build_spaces(cm)
    k = int(np.argmin(np.abs(ds_fields.step_time.values - float(a["protocol_times"][1]))))
    x = np.zeros(S.n_dofs)
    x[0:S.n_u:2] = ds_fields.u_r.values[k]
    x[1:S.n_u:2] = ds_fields.u_z.values[k]
    params = Parameters(schema.params_of(ds_fields))
    sl = postprocess.scan_line(S, params, x)
    ref, dfm = sl.radial_zone()
    return _check("radial_zone_shrinks", dfm / ref, 0.999, "thickness fraction with theta_def < 45 deg: deformed / reference",
                  {"reference_fraction": ref, "deformed_fraction": dfm})


PAPER = {"xi_comp": (-0.0403, 0.0423), "xi_ind": (-0.0283, 0.0311), "theta_min_strip_deg": 62.29}


def run_suite(quick: bool = False, progress=None) -> dict:
    """All checks. ``quick``: coarse meshes and small studies (minutes); otherwise the
    full sizes (default vs fine, Terzaghi to 1 %)."""
    say = progress or (lambda msg: log.info(msg))
    checks: list[Check] = []
    runs: dict[str, dict] = {}
    base = "coarse" if quick else "default"
    say("Terzaghi consolidation")
    checks.append(terzaghi(16, 20, limit=0.03) if quick else terzaghi(64, 160, limit=0.01))
    say("Hertz contact")
    checks.append(hertz(base, 0.01, limit=0.08 if quick else 0.05))
    say("Newton residual sequence")
    checks.append(newton_residuals(base))
    levels = ("coarse",) if quick else ("coarse", "default", "fine")
    relax = {}
    for lvl in levels:
        say(f"compression relaxation, mesh {lvl}")
        relax[lvl] = simulate("compression", "relaxation", mesh=lvl, fields=(lvl == base))
        runs[f"relaxation_compression_{lvl}"] = observables(relax[lvl]) | _solver_stats(relax[lvl])
    checks += relaxation_checks(relax[base])
    checks.append(scan_line_check(relax[base]))
    if not quick:
        checks += convergence("mesh", relax)
    # time-step study: every step of the adaptive run bisected once and twice (halving
    # the control's caps would not halve the steps: they grow by the iteration rule)
    g1 = relax[base].step_time.values[1:]
    g2 = bisected(g1)
    steps = {"dt_x1": relax[base]}
    for name, g in (("dt_x0.5", g2), ("dt_x0.25", bisected(g2))):
        say(f"time-step study {name} (every step bisected)")
        steps[name] = simulate("compression", "relaxation", mesh=base, step_times=g)
    checks += convergence("time_step", steps, limit=0.02)
    checks += time_error(steps)
    # the same study of the accurate integration (fibre sub-steps, local-error control)
    say("time-step study of the accurate integration (solver.ACCURATE)")
    a1 = simulate("compression", "relaxation", mesh=base, solver=ACCURATE)
    a2 = simulate("compression", "relaxation", mesh=base, step_times=bisected(a1.step_time.values[1:]), solver=ACCURATE)
    a4 = simulate("compression", "relaxation", mesh=base, step_times=bisected(a2.step_time.values[1:]), solver=ACCURATE)
    runs["relaxation_compression_accurate"] = observables(a1) | _solver_stats(a1)
    checks += time_error({"dt_x1": a1, "dt_x0.5": a2, "dt_x0.25": a4}, name="time_error_accurate",
                         what="the accurate integration (solver.ACCURATE)")
    pens = {}
    for eps in (0.25, 1.0, 4.0):
        say(f"penalty study {eps} MPa/um")
        pens[f"penalty_{eps:g}"] = relax[base] if eps == 1.0 else simulate("compression", "relaxation", mesh=base, penalty=eps)
    checks += convergence("penalty", pens, limit=0.02)
    say("indentation relaxation")
    ind = simulate("indentation", "relaxation", mesh=base)
    runs["relaxation_indentation"] = observables(ind) | _solver_stats(ind)
    say("cyclic compression")
    cyc = simulate("compression", "cyclic", mesh=base)
    runs["cyclic_compression"] = {"peak_force_uN": float(cyc.force_step.max()),
                                  "dissipated_work_pJ": dissipated_work(cyc)} | _solver_stats(cyc)
    checks += paper_facts(relax[base], ind, cyc)
    runs["relaxation_compression_" + base]["xi"] = volume_overshoot(relax[base])
    runs["relaxation_indentation"]["xi"] = volume_overshoot(ind)
    return {"quick": quick, "checks": [c.as_dict() for c in checks], "runs": runs, "paper": PAPER,
            "passed": all(c.passed for c in checks)}


def _solver_stats(ds) -> dict:
    a = ds.attrs
    return {"status": a["status"], "n_dofs": int(a["n_dofs"]), "n_steps": int(a["n_steps"]),
            "newton_iterations_per_step": float(a["newton_iterations_per_step"]), "wall_time_s": float(a["wall_time_s"])}
