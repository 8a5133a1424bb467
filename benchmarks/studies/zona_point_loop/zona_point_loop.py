"""Study: where does the compiled ZP point loop spend its time, and what do its levers give?

Question: the constitutive update is the largest share of a FOM run at the defaults. Of a
call of the compiled loop (``fom/_zona_jit.py``), how much is the viscous fibre update, how
much the tangents; what does the joint Newton of the fibre sub-steps save against the
nested scheme; and would reusing the previous Newton iterate's factorisation as a GMRES
preconditioner save the linear solves?

The loop's inputs are captured at three Newton iterations of the Table 1 compression
relaxation at the defaults (early in the ramp, late in the ramp, in the hold) and each
variant is timed on them (best of --repeats rounds of 5 calls). The linear systems of the
same run are captured too; GMRES (scipy) is preconditioned by the LU of the system ``lag``
solves earlier and its iterations to a relative residual of 1e-10 are counted.

Run: python benchmarks/studies/zona_point_loop/zona_point_loop.py
         [--out benchmarks/studies/zona_point_loop/zona_point_loop.json]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from oomech import provenance

#: Newton evaluations of the run whose point-loop inputs are captured
CAPTURE = (100, 400, 700)


def capture():
    """(kernel argument tuples at CAPTURE, the run's linear systems (K, b))."""
    from oomech.fom import _zona_jit, solver, zona_kernel
    from oomech.fom.simulate import simulate

    calls, systems, n = [], [], [0]
    kernel, solve = _zona_jit.kernel, solver.linear_solve

    def spy(*args):
        if n[0] in CAPTURE:
            calls.append(tuple(np.copy(a) if isinstance(a, np.ndarray) else a for a in args))
        n[0] += 1
        return kernel(*args)

    def spy_solve(K, b, permc_spec="MMD_AT_PLUS_A"):
        systems.append((K.copy(), b.copy(), permc_spec))
        return solve(K, b, permc_spec)

    zona_kernel._kernel.cache_clear()
    _zona_jit.kernel, solver.linear_solve = spy, spy_solve
    try:
        simulate("compression", "relaxation")
    finally:
        _zona_jit.kernel, solver.linear_solve = kernel, solve
        zona_kernel._kernel.cache_clear()
    return calls, systems


NAMES = ("F, M, w, paired, s_n, s_guess, use_guess, dt, n_sub, viscous, implicit, mat, rtol, maxiter, VI, VJ, "
         "FULL, S_out, P_out, sig_out, Cv_out, A_out, s_out, conv_out, it_out, F_n, path, tangent, "
         "joint_maxiter").split(", ")
#: position of each kernel argument
IX = {n: i for i, n in enumerate(NAMES)}


def time_kernel(args, repeats, **over) -> float:
    """Best time (ms) of one call with the named arguments replaced."""
    from oomech.fom import _zona_jit
    b = list(args)
    for k, v in over.items():
        b[IX[k]] = v
    _zona_jit.kernel(*b)
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(5):
            _zona_jit.kernel(*b)
        best = min(best, (time.perf_counter() - t0) / 5)
    return 1e3 * best


def gmres_iterations(systems, lags=(1, 2, 4)) -> dict:
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    def scaled(K):
        K = sp.csc_matrix(K)
        d = 1.0 / np.sqrt(np.abs(K.diagonal()))
        return sp.csc_matrix(sp.diags(d) @ K @ sp.diags(d)), d

    out = {}
    for lag in lags:
        its = []
        for i in range(20, len(systems) - lag, 7):
            (K0, _, order), (K1, b1, _) = systems[i], systems[i + lag]
            if K0.shape != K1.shape:
                continue
            K0s, d0 = scaled(K0)
            K1s, d1 = scaled(K1)
            lu = spla.splu(K0s, permc_spec=order, diag_pivot_thresh=0.0, options={"SymmetricMode": True})
            r = d0 / d1
            M = spla.LinearOperator(K1.shape, matvec=lambda v, lu=lu, r=r: r * lu.solve(r * v))
            n = [0]
            spla.gmres(K1s, d1 * b1, M=M, rtol=1e-10, atol=0.0, restart=100, maxiter=1,
                       callback=lambda _: n.__setitem__(0, n[0] + 1), callback_type="pr_norm")
            its.append(n[0])
        out[str(lag)] = {"systems": len(its), "median": float(np.median(its)), "max": int(max(its))}
    K, b, order = systems[len(systems) // 2]
    Ks, d = scaled(K)
    lu = spla.splu(Ks, permc_spec=order, diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    t0 = time.perf_counter()
    for _ in range(20):
        spla.splu(Ks, permc_spec=order, diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    factor = (time.perf_counter() - t0) / 20
    t0 = time.perf_counter()
    for _ in range(50):
        lu.solve(d * b)
    one = (time.perf_counter() - t0) / 50
    return {"preconditioned_by_lag": out, "dofs": int(K.shape[0]), "order": order, "factorisation_ms": 1e3 * factor,
            "lu_solve_ms": 1e3 * one}


def main(argv=None):
    from oomech.fom import _zona_jit, zona_kernel

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--out", default="benchmarks/studies/zona_point_loop/zona_point_loop.json")
    a = ap.parse_args(argv)
    calls, systems = capture()
    rows = []
    for k, args in zip(CAPTURE, calls):
        row = {"evaluation": k, "points": int(args[0].shape[0]), "families": int(args[2].shape[0])}
        for label, over in (("as run", {}), ("no tangent", {"tangent": False}), ("no viscous update", {"viscous": False}),
                            ("neither", {"viscous": False, "tangent": False}),
                            ("nested scheme only", {"joint_maxiter": 0}),
                            ("nested scheme only, no tangent", {"joint_maxiter": 0, "tangent": False})):
            row[label] = time_kernel(args, a.repeats, **over)
        out = list(args)
        out[IX["it_out"]] = np.zeros_like(args[IX["it_out"]])
        _zona_jit.kernel(*out)
        its = out[IX["it_out"]]
        row["points_updated"] = int((its > 0).sum())
        row["joint_iterations_max"] = int(its.max())
        row["fallbacks"] = int((its > zona_kernel.JOINT_MAXITER).sum())
        rows.append(row)
        print(row, flush=True)
    result = {"question": "time of the compiled ZP point loop by part; joint Newton against the nested "
                          "scheme; a lagged factorisation as a GMRES preconditioner",
              "joint_maxiter": zona_kernel.JOINT_MAXITER, "kernel_ms": rows, "linear": gmres_iterations(systems)}
    provenance.write(result, a.out, argv)
    print(result["linear"])


if __name__ == "__main__":
    main()
