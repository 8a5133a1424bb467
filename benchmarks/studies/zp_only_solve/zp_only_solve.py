"""How much of the FOM's linear solve is the ooplasm's? The factorisation of a Newton
Jacobian against that of its ZP block alone (the ZP displacements and chemical potential),
each in its own METIS nested-dissection order, scaled, SuperLU without pivoting as
``fom.solver.linear_solve`` calls it.

An upper bound on what an ooplasm without dofs of its own could save in the solves (the
ooplasm's shear modulus, 1 Pa, is 1e-4 of the ZP matrix's; a hydrostatic, enclosed-volume
ooplasm would add one pressure unknown coupled to the interface's displacements).

    python benchmarks/studies/zp_only_solve/zp_only_solve.py --out benchmarks/studies/zp_only_solve/zp_only_solve.json
"""
from __future__ import annotations

import argparse
import time

import numpy as np


def capture(case, mesh, seconds):
    from oomech.fom import problem as problem_mod
    from oomech.fom import solver
    from oomech.fom.simulate import simulate
    saved, spaces = [], {}
    plain_solve, plain_init = solver.solve_reduced, problem_mod.CellProblem.__init__

    def rec(pattern, coo, b):
        saved[:] = [(pattern.matrix(coo).tocsc(), pattern.free.copy())]      # the last one
        return plain_solve(pattern, coo, b)

    def init(self, *a, **k):
        plain_init(self, *a, **k)
        spaces["s"] = self.spaces
    solver.solve_reduced, problem_mod.CellProblem.__init__ = rec, init
    try:
        simulate(case, "relaxation", mesh=mesh, max_wall=seconds)
    finally:
        solver.solve_reduced, problem_mod.CellProblem.__init__ = plain_solve, plain_init
    return saved[0], spaces["s"]


def factorise(A, repeats=5):
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from oomech.fom import assembly
    A = A.tocsc()
    order = assembly.nested_dissection(A.indices, A.indptr, A.shape[0])
    Ap = A[order][:, order].tocsc()
    d = 1.0 / np.sqrt(np.abs(Ap.diagonal()))
    As = (sp.diags(d) @ Ap @ sp.diags(d)).tocsc()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        lu = spla.splu(As, permc_spec="NATURAL", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        ts.append(time.perf_counter() - t0)
    return {"dofs": int(A.shape[0]), "nnz": int(A.nnz), "fill": int(lu.L.nnz + lu.U.nnz), "factor_s": min(ts)}


def main(argv=None):
    from oomech import provenance
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", default="graded-layers")
    ap.add_argument("--seconds", type=float, default=20.0, help="wall time of the run the Jacobian is taken from")
    ap.add_argument("--out", default="benchmarks/studies/zp_only_solve/zp_only_solve.json")
    a = ap.parse_args(argv)
    out = {"question": __doc__.splitlines()[0], "mesh": a.mesh, "cases": {}}
    for case in ("compression", "indentation"):
        (K, free), S = capture(case, a.mesh, a.seconds)
        keep = np.zeros(S.n_dofs, bool)
        keep[np.unique(S.zp.udofs)] = True
        keep[np.unique(S.zp.qdofs)] = True
        keep = keep[np.nonzero(free)[0]]
        full, zp = factorise(K), factorise(K[keep][:, keep])
        out["cases"][case] = {"full": full, "zp_only": zp, "factor_ratio": zp["factor_s"] / full["factor_s"],
                              "fill_ratio": zp["fill"] / full["fill"]}
        print(case, out["cases"][case], flush=True)
    provenance.write(out, a.out, argv)


if __name__ == "__main__":
    main()
