"""Study (2026-12-22): where does the FOM's mesh error sit, and which cells pay for it?

The relaxations at Table 1 (compression and indentation), the candidate integration of
issue 45 (implicit fibre update, 2 sub-steps, ramp steps of at most 0.005, step error
control force_tol = 0.5 uN, volume_tol = 5e-4), scored against the converged references
of ``benchmarks/fom_convergence/``: max |dF| / F_peak (%) and max |dV_ZP| (pp) for meshes
that refine one part at a time (arc cells on the equator half, on the pole half, ZP
layers). Two checks of the usual suspects, on the coarse mesh against a 24 x 12 one:
the sealed/drained switch of the surface (every surface vertex kept drained) and the
contact quadrature (16 points per facet instead of 6).

    python benchmarks/studies/mesh_grading/mesh_grading.py --out benchmarks/studies/mesh_grading/mesh_grading.json
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from oomech import provenance

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))
import fom_convergence as fc  # noqa: E402  (benchmarks/ is not a package)

CANDIDATE = {"viscous_scheme": "implicit", "viscous_substeps": 2, "max_delta_step": 0.005,
             "force_tol": 0.5, "volume_tol": 5e-4}
#: (arc cells equator half, pole half, ZP layers)
MESHES = {"compression": [(8, 8, 4), (8, 8, 8), (8, 8, 16), (16, 16, 4), (16, 16, 8), (8, 16, 8), (4, 16, 8),
                          (16, 8, 8), (16, 4, 8), (16, 8, 6)],
          "indentation": [(16, 4, 8), (16, 8, 6), (16, 8, 8), (16, 16, 8)]}


def _run(case, protocol, n, n_pole, m, solver=CANDIDATE):
    from oomech.fom import mesh
    cm = mesh.build(case, mesh.Geometry(), n=n, m=m, n_pole=n_pole)
    ds, cpu = fc._run(case, protocol, {}, mesh=cm, solver=solver)
    return ds, cpu, cm


def _check(case, protocol, label, patch=None):
    """Coarse (8 x 8 x 4) and 24 x 24 x 12 meshes with ``patch`` applied: their difference."""
    from oomech.fom import problem, spaces
    saved = (problem.CellProblem.free_mask, spaces.build_spaces.__defaults__)
    try:
        if patch == "drained":
            def free_mask(self, state):
                free = np.ones(self.spaces.n_dofs, dtype=bool)
                free[self._fixed_u] = False
                free[self.spaces.mu_offset + self.surface_vertices] = False
                return free
            problem.CellProblem.free_mask = free_mask
        elif patch == "contact16":
            d = list(spaces.build_spaces.__defaults__)
            d[1] = 16
            spaces.build_spaces.__defaults__ = tuple(d)
        c = fc._curves(_run(case, protocol, 8, 8, 4)[0])
        f = fc._curves(_run(case, protocol, 24, 24, 12)[0])
    finally:
        problem.CellProblem.free_mask, spaces.build_spaces.__defaults__ = saved
    r = fc._diff(c, f)
    print(f"{label:40s} coarse vs 24x24x12: F {r['force_error_max_pct']:.2f} % V {r['volume_zp_error_max_pp']:.3f} pp",
          flush=True)
    return r


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(HERE / "mesh_grading.json"))
    ap.add_argument("--skip-checks", action="store_true", help="only the mesh variants")
    a = ap.parse_args(argv)
    rows = {}
    for case, meshes in MESHES.items():
        ref = fc.load_reference("table1", case, "relaxation")[0]
        for n, n_pole, m in meshes:
            ds, cpu, cm = _run(case, "relaxation", n, n_pole, m)
            r = fc._diff(fc._curves(ds), ref) | {"cpu_s": cpu, "steps": int(ds.step_time.size - 1),
                                                 "triangles": int(cm.t.shape[1])}
            rows[f"{case} {n}/{n_pole}/{m}"] = r
            print(f"{case:12s} {n:2d}/{n_pole:2d}/{m:2d}  F {r['force_error_max_pct']:.3f} %  "
                  f"V {r['volume_zp_error_max_pp']:.3f} pp  {cpu:.1f} s", flush=True)
    checks = {}
    if not a.skip_checks:
        for label, patch in (("as is", None), ("every surface vertex drained", "drained"),
                             ("16 contact points per facet", "contact16")):
            checks[label] = _check("compression", "relaxation", label, patch)
    provenance.write({"question": __doc__.splitlines()[0], "integration": CANDIDATE,
                   "reference": "benchmarks/fom_convergence/table1_*_relaxation.nc",
                   "meshes (equator arc / pole arc / ZP layers)": rows, "coarse_vs_24x24x12": checks,
                   "cpu_note": "process time, with other work on the machine"}, a.out)


if __name__ == "__main__":
    main()
