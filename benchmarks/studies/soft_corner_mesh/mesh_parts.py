"""Study (2026-12-24): which part of the mesh is too coarse at the soft large corner?

Question: at the soft large corner's compression relaxation the graded mesh (16 arcs on
the equator half, 8 on the pole half, 8 ZP layers) is about 2 % of the peak force from the
fine one (32, 32, 16). Is it the arcs near the equator, the arcs near the poles, or the
layers through the zona, and would refining that part alone close the gap?

Each mesh runs the curve once with the defaults' integration (its steps adapt as usual);
errors on the reference's 10 Hz grid against the fine-mesh run of the same integration
(the mesh's own error) and against the converged reference
(benchmarks/fom_convergence/fast_soft_large_compression_relaxation.nc).

    python benchmarks/studies/soft_corner_mesh/mesh_parts.py --only "graded;graded, layers x2;graded, equator arcs x2;graded, pole arcs x2;graded, all x2 (graded-fine)" --out benchmarks/studies/soft_corner_mesh/mesh_parts.json
    python benchmarks/studies/soft_corner_mesh/mesh_parts.py --only "graded, layers x2, local error 0.1 uN / 1e-4;graded, layers x2, fixed grid of 240 ramp steps" --out benchmarks/studies/soft_corner_mesh/mesh_parts_integration.json
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
import fom_convergence as fc  # noqa: E402

from oomech import provenance
from oomech.fom import mesh as mesh_mod

#: (equator-half arcs, pole-half arcs, ZP layers), as fom.mesh.LEVELS
MESHES = {"graded": (16, 8, 8), "graded, layers x2": (16, 8, 16), "graded, equator arcs x2": (32, 8, 8),
          "graded, pole arcs x2": (16, 16, 8), "graded, all x2 (graded-fine)": (32, 16, 16), "fine": (32, 32, 16)}
#: the integration's part on the mesh with the ZP layers doubled: name -> (mesh, solver
#: table over the defaults, fixed step rule of fom_convergence.STEP_RULES or None)
INTEGRATIONS = {"graded, layers x2, local error 0.1 uN / 1e-4": ((16, 8, 16), {"force_tol": 0.1, "volume_tol": 1e-4}, None),
                "graded, layers x2, fixed grid of 240 ramp steps": ((16, 8, 16), None, "defaults-grid240h80")}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).with_name("mesh_parts.json")))
    ap.add_argument("--only", default="", help="semicolon-separated names of MESHES and INTEGRATIONS (default all)")
    a = ap.parse_args(argv)
    ref = fc.load_reference("fast_soft_large", "compression", "relaxation")[0]
    runs = {n: (m, None, None) for n, m in MESHES.items()} | INTEGRATIONS
    names = [n for n in runs if not a.only or n in a.only.split(";")]
    if "fine" not in names and any(n in MESHES for n in names):     # the mesh errors' yardstick
        names.append("fine")
    curves, out = {}, {}
    for name in names:
        level = "study-" + name
        mesh, solver, rule = runs[name]
        mesh_mod.LEVELS[level] = mesh
        steps = None if rule is None else fc._grid_steps(rule, "compression", "relaxation", fc.POINTS["fast_soft_large"])
        ds, cpu = fc._run("compression", "relaxation", fc.POINTS["fast_soft_large"], mesh=level, solver=solver,
                          step_times=steps)
        curves[name] = fc._curves(ds)
        out[name] = {"arcs_equator_pole_layers": list(mesh), "solver": solver, "step_rule": rule, "cpu_s": cpu,
                     "steps": int(ds.attrs["n_steps"]), "vs_reference": fc._diff(curves[name], ref)}
        print(name, out[name], flush=True)
    for name in names:
        if name in MESHES:
            out[name]["vs_fine_mesh_same_integration"] = fc._diff(curves[name], curves["fine"])
    provenance.write({"question": "which part of the graded mesh (equator arcs, pole arcs, ZP layers) is too coarse at the "
                                  "soft large corner's compression relaxation?", "point": "fast_soft_large",
                      "curve": "compression relaxation", "meshes": out}, a.out, argv)


if __name__ == "__main__":
    main()
