"""Speed of the full-order model: compression relaxation (ramp + 300 s hold).

Run: python benchmarks/fom_speed.py [--levels coarse default] [--out benchmarks/fom_speed.json]

For each mesh level: wall time, steps, Newton iterations per step and the split between
constitutive update, the rest of the assembly and the linear solves, with the compiled
material point loops (numba) and with the vectorised numpy reference (OOMECH_NO_JIT=1,
run in a subprocess so both are timed in one run of this script). On one Jacobian of
the default mesh it also times the linear solver used (scaled, METIS nested-dissection
order, no pivoting) against the symmetric MMD order and SuperLU's default (COLAMD,
partial pivoting).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from oomech import provenance


def relaxation(level, jit=True):
    if not jit:
        import json
        import os
        import subprocess
        import sys

        env = dict(os.environ, OOMECH_NO_JIT="1")
        code = f"import json, sys; sys.path.insert(0, {os.path.dirname(__file__)!r}); " \
               f"import fom_speed; print(json.dumps(fom_speed.relaxation({level!r})))"
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])
    from oomech.fom.simulate import simulate

    ds = simulate("compression", "relaxation", mesh=level)
    a = ds.attrs
    return {"n_dofs": int(a["n_dofs"]), "n_steps": int(a["n_steps"]), "status": a["status"],
            "newton_iterations_per_step": float(a["newton_iterations_per_step"]),
            "n_newton_iterations": int(a["n_newton_iterations"]),
            "wall_time_s": float(a["wall_time_s"]), "constitutive_s": float(a["time_constitutive_s"]),
            "assembly_s": float(a["time_assembly_s"]), "linear_solve_s": float(a["time_solve_s"]),
            "peak_force_uN": float(ds.force_step.max()), "final_force_uN": float(ds.force_step[-1])}


def linear_solvers(level="default", repeat=5):
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from oomech.fom import solver
    from oomech.fom.simulate import relaxation_problem

    P = relaxation_problem(level)
    st = solver.advance(P, P.initial_state(), tuple(np.arange(0.25, 5.01, 0.25)))
    ev = P.evaluate(st.x, st, 5.25)
    pat = P.scatter.reduced(P.free_mask(st))
    K = pat.matrix(ev.coo)
    b = -ev.residual[pat.free]

    def best(fun):
        ts = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            x = fun()
            ts.append(time.perf_counter() - t0)
        return min(ts), x

    t_chosen, x1 = best(lambda: solver.solve_reduced(pat, ev.coo, b))
    t_mmd, x3 = best(lambda: solver.linear_solve(K, b))
    t_colamd, x2 = best(lambda: spla.splu(K.tocsc(), permc_spec="COLAMD").solve(b))
    d = 1.0 / np.sqrt(np.abs(K.diagonal()))
    Ks = (sp.diags(d) @ K @ sp.diags(d)).tocsc()
    Kp = pat.permuted_matrix(ev.coo)
    dp = 1.0 / np.sqrt(np.abs(Kp.diagonal()))
    opts = {"diag_pivot_thresh": 0.0, "options": {"SymmetricMode": True}}
    fill_chosen = spla.splu((sp.diags(dp) @ Kp @ sp.diags(dp)).tocsc(), permc_spec="NATURAL", **opts)
    fill_mmd = spla.splu(Ks, permc_spec="MMD_AT_PLUS_A", **opts)
    fill_colamd = spla.splu(K.tocsc(), permc_spec="COLAMD")
    rel = lambda x: float(np.linalg.norm(K @ x - b) / np.linalg.norm(b))   # noqa: E731
    return {"n": int(K.shape[0]), "nnz": int(K.nnz), "order_chosen": "metis" if pat.order is not None else "mmd",
            "chosen_s": t_chosen, "mmd_no_pivoting_s": t_mmd, "colamd_partial_pivoting_s": t_colamd,
            "speedup_vs_colamd": t_colamd / t_chosen, "speedup_vs_mmd": t_mmd / t_chosen,
            "fill_chosen": int(fill_chosen.L.nnz + fill_chosen.U.nnz),
            "fill_mmd": int(fill_mmd.L.nnz + fill_mmd.U.nnz),
            "fill_colamd": int(fill_colamd.L.nnz + fill_colamd.U.nnz),
            "relative_residual_chosen": rel(x1), "relative_residual_mmd": rel(x3),
            "relative_residual_colamd": rel(x2)}


def main():

    ap = argparse.ArgumentParser()
    ap.add_argument("--levels", nargs="+", default=["coarse", "default"])
    ap.add_argument("--out", default="benchmarks/fom_speed.json")
    args = ap.parse_args()
    out = {"goals": {"coarse_wall_s": 5.0, "default_wall_s": 20.0, "newton_iterations_per_step": 5.0},
           "relaxation": {lvl: relaxation(lvl) for lvl in args.levels},
           "relaxation_numpy_reference": {lvl: relaxation(lvl, jit=False) for lvl in args.levels},
           "linear_solver_default_mesh": linear_solvers("default")}
    out["speedup_compiled_vs_numpy"] = {lvl: out["relaxation_numpy_reference"][lvl]["wall_time_s"]
                                        / out["relaxation"][lvl]["wall_time_s"] for lvl in args.levels}
    provenance.write(out, args.out)
    for key in ("relaxation", "relaxation_numpy_reference"):
        for lvl, r in out[key].items():
            print(f"{key} {lvl}: {r['n_dofs']} dofs, {r['wall_time_s']:.1f} s, {r['n_steps']} steps, "
                  f"{r['newton_iterations_per_step']:.2f} it/step; constitutive {r['constitutive_s']:.1f} s, "
                  f"assembly {r['assembly_s']:.1f} s, solve {r['linear_solve_s']:.1f} s")
    ls = out["linear_solver_default_mesh"]
    print(f"linear solver: chosen {1e3 * ls['chosen_s']:.1f} ms, MMD {1e3 * ls['mmd_no_pivoting_s']:.1f} ms, "
          f"COLAMD {1e3 * ls['colamd_partial_pivoting_s']:.1f} ms; fill {ls['fill_chosen']} / {ls['fill_mmd']} / "
          f"{ls['fill_colamd']}")


if __name__ == "__main__":
    main()
