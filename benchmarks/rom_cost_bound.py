"""The largest online speed-up a hyper-reduced Galerkin ROM can have on this FOM.

The ROM marches with the FOM's step control and takes about as many steps and Newton
iterations (``rom_galerkin.py`` records both), so its speed-up is bounded by the cost of
one FOM iteration over one ROM iteration. This times both, per mesh level, at the same converged state of a FOM run
(compression, ramp and a short hold, on the accurate time integration the ROM is
benchmarked on):

* FOM iteration: the residual and Jacobian on every element and the sparse solve;
* ROM iteration with k sampled ZP and OP elements: the unknowns on the touched dofs,
  the residual and Jacobian on the sampled elements (with the whole contact surface),
  the reduced residual and Jacobian, and the dense solve; the basis is random with the
  reference basis's shape (63 u, 30 mu, 3 p columns): the cost depends on its shape only.

The samples are the ECSW samples that met the accuracy goal in ``rom_galerkin*.json``
(where measured), fractions of every element, and one ZP and one OP element (the floor:
what the contact surface, the interface volumes and the reduced algebra cost alone). Also
written: the FOM run's own cost per evaluation and the fibre kernel's cost per ZP point.

Run: python benchmarks/rom_cost_bound.py [--levels coarse default] [--out benchmarks/rom_cost_bound.json]
"""
from __future__ import annotations

import argparse
import dataclasses
import logging
import time

import numpy as np

from oomech import provenance

log = logging.getLogger("rom_cost_bound")

#: ECSW samples (ZP, OP elements) at tolerance 1e-2 of the compression-relaxation benchmark
#: runs (benchmarks/rom_galerkin.json and rom_galerkin_default.json)
ECSW_SAMPLES = {"coarse": (128, 66), "default": (342, 58)}
FRACTIONS = (1.0, 0.5, 0.25, 0.1, 0.03)
MODES = (63, 30, 3)          # u (with 3 supremizers), mu, p columns of the reference basis


def timed(f, repeats):
    """(median seconds of ``repeats`` calls of f after one untimed call, f's last result)"""
    ts, out = [], f()
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = f()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), out


def fom_run(level, hold):
    """The FOM on the short protocol, counting residual evaluations: (problem, final
    state, protocol, statistics)."""
    from oomech import tolerances
    from oomech.fom import mesh as mesh_mod
    from oomech.fom import problem, solver, spaces
    from oomech.fom import protocol as protocol_mod
    from oomech.fom.parameters import Parameters
    from oomech.fom.simulate import DEFAULT_PENALTY, obstacles
    from oomech.fom.solver_table import ACCURATE, solver_settings

    cm = mesh_mod.build("compression", None, level)
    prot = protocol_mod.relaxation(cm.geometry.D, hold=hold)
    place = obstacles("compression", cm.geometry)
    P = problem.CellProblem(spaces.build_spaces(cm), Parameters(), DEFAULT_PENALTY,
                            lambda t: place(float(prot(t))))
    calls = [0]
    evaluate = P.evaluate

    def counting(*a, **k):
        calls[0] += 1
        return evaluate(*a, **k)

    P.evaluate = counting                  # an instance attribute: integrate's shallow copy keeps it
    tol, step = solver_settings(ACCURATE)
    stepping = dataclasses.replace(solver.Stepping(), **step)
    t0 = time.perf_counter()
    with tolerances.override(**tol):
        traj = solver.integrate(P, prot, place, stepping)
    wall = time.perf_counter() - t0
    if traj.status != "ok":
        raise RuntimeError(f"FOM run on the {level} mesh failed: {traj.reason}")
    P.evaluate = evaluate
    its = sum(r.iterations for r in traj.records)
    S = P.spaces
    stats = {"wall_s": wall, "steps": len(traj.records) - 1, "newton_iterations": int(its), "evaluations": calls[0],
             "ms_per_evaluation": 1e3 * wall / calls[0], "constitutive_s": P.timers["constitutive"],
             "linear_solve_s": traj.timings["solve"], "n_dofs": int(S.n_dofs),
             "zp_elements": int(S.zp.shape[0]), "op_elements": int(S.op.shape[0]),
             "zp_points": int(S.zp.shape[0] * S.zp.shape[1]),
             "kernel_us_per_zp_point": 1e6 * P.timers["constitutive"] / (calls[0] * S.zp.shape[0] * S.zp.shape[1])}
    return P, traj.final_state, prot, stats, cm


def fom_iteration(P, state, t, repeats):
    """Median seconds of one FOM Newton iteration (evaluation + sparse solve) at ``state``."""
    from oomech.fom import solver

    free = P.free_mask(state)
    pattern = P.scatter.reduced(free)
    te, ev = timed(lambda: P.evaluate(state.x, state, t), repeats)
    ts, _ = timed(lambda: solver.solve_reduced(pattern, ev.coo, -ev.residual[pattern.free]), repeats)
    return te + ts, te, ts


def random_rom(S, level, rng):
    """A Galerkin ROM object with a random block basis of the reference basis's shape."""
    from oomech.rom.galerkin import GalerkinROM

    V = np.zeros((S.n_dofs, sum(MODES)))
    ranges = [(0, S.n_u), (S.mu_offset, S.p_offset), (S.p_offset, S.n_dofs)]
    col, blocks = 0, {}
    for name, k, (a, b) in zip(("u", "mu", "p"), MODES, ranges):
        q, _ = np.linalg.qr(rng.standard_normal((b - a, k)))
        V[a:b, col:col + k] = q
        blocks[name] = (col, col + k)
        col += k
    return GalerkinROM("compression", level, {"kind": "relaxation", "options": []}, V, blocks, 3, None)


def rom_iteration(rom, P, state, t, zp_rows, op_rows, repeats):
    """Median seconds of one reduced Newton iteration with the sampled elements, at the
    FOM's ``state`` (its internal variables restricted to the sample)."""
    from oomech.fom.problem import State
    from oomech.rom import galerkin

    w_zp = np.full(zp_rows.size, P.spaces.zp.shape[0] / zp_rows.size)
    w_op = np.full(op_rows.size, P.spaces.op.shape[0] / op_rows.size)
    r = rom.with_sampling(zp_rows, w_zp, op_rows, w_op)
    R = galerkin._Reduced(r, P.params, None, P.penalty)      # the default geometry, as the FOM run's
    R.set_obstacles(P.obstacles_at)
    st = State(state.time, state.x, state.s[zp_rows], state.J[zp_rows], state.in_contact,
               {k: v[zp_rows] for k, v in state.extra.items()})
    tv = R.touched
    Vf = R.Vt
    Vfd, Vd = R.gathered(Vf), R.Vd
    a = Vf.T @ state.x[tv]               # the state's coefficients (any a: the cost is the same)

    def iteration():
        x = R.expand(a)
        x[tv] = state.x[tv]              # evaluate at the FOM's state, where its kernel was timed
        ev = R.evp.evaluate(x, st, t)
        rr = Vf.T @ ev.residual[tv]
        K = R.reduced_jacobian(ev.coo, Vfd, Vd)
        return np.linalg.solve(K + 1e-9 * np.eye(K.shape[0]), -rr)

    sec, _ = timed(iteration, repeats)
    return sec, int(tv.size)


def main(argv=None):
    from oomech.threads import limited

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", nargs="+", default=["coarse", "default"], choices=["coarse", "default", "fine"])
    ap.add_argument("--hold", type=float, default=20.0, help="hold of the FOM run after its 16 s ramp, s")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--out", default="benchmarks/rom_cost_bound.json")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    rng = np.random.default_rng(0)
    out = {"protocol": f"compression relaxation, ramp then {a.hold:g} s hold, accurate time integration",
           "modes": dict(zip(("u", "mu", "p"), MODES)), "levels": {}}
    with limited(1):                       # as the ROM and the FOM march (Stepping.blas_threads)
        for level in a.levels:
            log.info("%s mesh: FOM run", level)
            P, state, prot, stats, cm = fom_run(level, a.hold)
            t = state.time + 0.5
            fom_s, fom_eval_s, fom_solve_s = fom_iteration(P, state, t, a.repeats)
            rom = random_rom(P.spaces, level, rng)
            nz, no = P.spaces.zp.shape[0], P.spaces.op.shape[0]
            samples = [("one ZP and one OP element", 1, 1)]
            if level in ECSW_SAMPLES:
                samples.append(("ECSW 1e-2 (measured sample)",) + ECSW_SAMPLES[level])
            samples += [(f"{f:g} of the elements", max(1, round(f * nz)), max(1, round(f * no))) for f in FRACTIONS]
            rows = []
            for name, kz, ko in samples:
                zr = np.sort(rng.choice(nz, kz, replace=False))
                orr = np.sort(rng.choice(no, ko, replace=False))
                sec, touched = rom_iteration(rom, P, state, t, zr, orr, a.repeats)
                rows.append({"sample": name, "zp_elements": int(kz), "op_elements": int(ko), "touched_dofs": touched,
                             "rom_ms_per_iteration": 1e3 * sec, "speedup_bound": fom_s / sec})
                log.info("%s: %s (%d + %d elements): ROM %.2f ms, FOM %.2f ms per iteration, bound %.1fx",
                         level, name, kz, ko, 1e3 * sec, 1e3 * fom_s, fom_s / sec)
            out["levels"][level] = {"fom_run": stats, "fom_ms_per_iteration": 1e3 * fom_s,
                                    "fom_ms_evaluate": 1e3 * fom_eval_s, "fom_ms_solve": 1e3 * fom_solve_s,
                                    "samples": rows}
    provenance.write(out, a.out)
    log.info("wrote %s", a.out)


if __name__ == "__main__":
    main()
