"""Study (2026-12-23): do fibre sub-steps along the loading path remove the ramp's time error?

Question: the fibre update's sub-steps all took the stretch at the end of the step,
lambda_(n+1), so more sub-steps did not follow the loading within a step. Is that the
first-order ramp error seen at the soft large corner and the slow corner's cycle
(docs/studies/2026-12-23-time-error-at-the-soft-corner.md)?

First run (commit 3f98f69) on a prototype of the compiled point loop changed in memory;
the same scheme is now product code (``tolerances.viscous_stretch = "path"``: sub-step k
of m takes lambda_k^2 = lambda_n^2 + (k/m) (lambda_(n+1)^2 - lambda_n^2) in the
non-equilibrium branch, with its share k/m of d lambda^2 / dC in the chained tangent; the
matrix part of g stays at the step's end), which reproduces the prototype's numbers
(benchmarks/fom_convergence_path.json). This script runs the variants with the product
setting. Graded mesh, the candidate integration of issue 45, scored against the
committed references.

    python benchmarks/studies/fibre_path/fibre_path.py --out benchmarks/studies/fibre_path/fibre_path.json
    python benchmarks/studies/fibre_path/fibre_path.py --variants "NAME;NAME" --merge
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
import fom_convergence as fc  # noqa: E402

from oomech import provenance

CANDIDATE = dict(fc.SETTINGS["implicit2-ramp0.005-tol0.5-graded"][1]) | {"viscous_stretch": "end"}
PATH = {"viscous_stretch": "path"}
#: name -> (point, case:protocol, solver changes to CANDIDATE)
VARIANTS = {
    "soft large corner, end-of-step stretch (the candidate)": ("fast_soft_large", "compression:relaxation", {}),
    "soft large corner, along the path, 2 sub-steps": ("fast_soft_large", "compression:relaxation", PATH),
    "soft large corner, along the path, 4 sub-steps": ("fast_soft_large", "compression:relaxation",
                                                       PATH | {"viscous_substeps": 4}),
    "soft large corner, along the path, 8 sub-steps": ("fast_soft_large", "compression:relaxation",
                                                       PATH | {"viscous_substeps": 8}),
    "soft large corner, along the path, 2 sub-steps, ramp steps delta 0.0025": (
        "fast_soft_large", "compression:relaxation", PATH | {"max_delta_step": 0.0025}),
    "soft large corner, along the path, 4 sub-steps, ramp steps delta 0.0025": (
        "fast_soft_large", "compression:relaxation", PATH | {"viscous_substeps": 4, "max_delta_step": 0.0025}),
    "slow corner cycle, end-of-step stretch (the candidate)": ("slow", "compression:cyclic", {}),
    "slow corner cycle, along the path, 2 sub-steps": ("slow", "compression:cyclic", PATH),
    "Table 1 compression relaxation, along the path, 2 sub-steps": ("table1", "compression:relaxation", PATH),
    "Table 1 compression relaxation, along the path, 4 sub-steps": ("table1", "compression:relaxation",
                                                                    PATH | {"viscous_substeps": 4}),
    "fast corner indentation relaxation, along the path, 2 sub-steps": ("fast", "indentation:relaxation", PATH),
    "Table 1 indentation cycle, along the path, 2 sub-steps": ("table1", "indentation:cyclic", PATH),
    "slow corner compression relaxation, along the path, 2 sub-steps": ("slow", "compression:relaxation", PATH),
}


def main(argv=None):

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default="all", help="semicolon-separated names (default all)")
    ap.add_argument("--out", default="benchmarks/studies/fibre_path/fibre_path.json")
    ap.add_argument("--merge", action="store_true", help="keep the other variants of an existing --out")
    a = ap.parse_args(argv)
    names = list(VARIANTS) if a.variants == "all" else a.variants.split(";")
    old = json.loads(Path(a.out).read_text()) if a.merge and Path(a.out).is_file() else {}
    rows = dict(old.get("variants", {}))
    for name in names:
        point, curve, changes = VARIANTS[name]
        case, protocol = curve.split(":")
        tab = CANDIDATE | changes
        ref, _ = fc.load_reference(point, case, protocol)
        ds, cpu = fc._run(case, protocol, fc.POINTS[point], mesh="graded", solver=tab)
        rows[name] = fc._diff(fc._curves(ds), ref) | {
            "point": point, "curve": curve, "along_the_path": tab["viscous_stretch"] == "path", "solver": tab,
            "cpu_s": cpu, "steps": int(ds.step_time.size - 1),
            "newton_iterations_per_step": float(ds.attrs["newton_iterations_per_step"])}
        print(name, {k: v for k, v in rows[name].items() if k != "solver"}, flush=True)
    now = provenance.stamp(argv)
    runs = old.get("runs", [{"commit": old["commit"], "date": old["date"]}] if "commit" in old else [])
    provenance.write({"question": __doc__.splitlines()[0],
                   "runs": runs + [{"commit": now["commit"], "date": now["date"], "variants": names}],
                   "mesh": "graded", "variants": rows}, a.out)


if __name__ == "__main__":
    main()
