"""Is a faster sparse direct solver worth a dependency? SuperLU (the FOM's) against MKL
PARDISO (pypardiso) on the FOM's own Newton matrices.

Captures Jacobians of the Table 1 relaxations (graded mesh, the defaults) at random Newton
iterations, then times one solve of each: SuperLU as the FOM calls it
(``fom.solver.linear_solve`` on the nested-dissection-ordered matrix, NATURAL order),
SuperLU with its own MMD order, and PARDISO (analysis, factorisation and solve, one
thread; the FOM's pattern changes with the contact set, so the analysis is not reused).

    pip install pypardiso      # (pulls MKL, about 200 MB)
    OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 python benchmarks/studies/sparse_solvers/sparse_solvers.py \
        --out benchmarks/studies/sparse_solvers/sparse_solvers.json
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from oomech import provenance


def capture(case, n=8, seed=0):
    import scipy.sparse as sp

    from oomech.fom import solver
    from oomech.fom.simulate import simulate

    rng = np.random.default_rng(seed)
    saved, orig = [], solver.linear_solve

    def rec(K, b, permc_spec="MMD_AT_PLUS_A"):
        if rng.random() < 0.3:
            saved.append((sp.csc_matrix(K), b.copy()))
        return orig(K, b, permc_spec)
    solver.linear_solve = rec
    try:
        simulate(case, "relaxation", max_wall=120)
    finally:
        solver.linear_solve = orig
    return saved[-n:]


def main(argv=None):
    import pypardiso

    from oomech.fom.solver import linear_solve

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/studies/sparse_solvers/sparse_solvers.json")
    ap.add_argument("--repeats", type=int, default=10)
    a = ap.parse_args(argv)
    out = {"question": __doc__.splitlines()[0], "cases": {}}
    for case in ("compression", "indentation"):
        mats = capture(case)
        t = {"superlu_fom_order_s": [], "superlu_mmd_s": [], "pardiso_s": []}
        err = 0.0
        ps = pypardiso.PyPardisoSolver(mtype=11)      # real nonsymmetric

        def pardiso(K, b):
            ps.free_memory(everything=True)          # analysis, factorisation and solve every time
            return ps.solve(K, b)
        for K, b in mats:
            K = K.tocsr()
            for key, f in (("superlu_fom_order_s", lambda: linear_solve(K, b, "NATURAL")),
                           ("superlu_mmd_s", lambda: linear_solve(K, b)),
                           ("pardiso_s", lambda: pardiso(K, b))):
                t0 = time.perf_counter()
                for _ in range(a.repeats):
                    x = f()
                t[key].append((time.perf_counter() - t0) / a.repeats)
                if key == "superlu_fom_order_s":
                    x_ref = x
                else:
                    err = max(err, float(np.abs(x - x_ref).max() / np.abs(x_ref).max()))
        row = {k: float(np.median(v)) for k, v in t.items()}
        row |= {"dofs": int(mats[0][0].shape[0]), "nnz": int(mats[0][0].nnz), "matrices": len(mats),
                "max_relative_difference": err,
                "pardiso_over_fom": row["pardiso_s"] / row["superlu_fom_order_s"]}
        out["cases"][case] = row
        print(case, row)
    provenance.write(out, a.out)


if __name__ == "__main__":
    main()
