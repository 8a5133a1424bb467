"""Study (2026-12-23): why does the candidate integration miss the soft large corner?

Question: the candidate defaults of issue 45 (implicit fibre update, 2 sub-steps, ramp
steps of delta 0.005, the local-error control at 0.5 uN / 5e-4) are within 1 % / 0.3 pp
of the converged reference on ten curves but 4.2 % off on the soft large corner's
compression relaxation (benchmarks/fom_convergence.py, point ``fast_soft_large``). Is
that the mesh or the time integration, and where in the curve?

Each variant runs the curve once; errors against the committed reference
(benchmarks/fom_convergence/fast_soft_large_compression_relaxation.nc) on its 10 Hz grid,
with the time of the largest force error and the steps the run took around it.

    python benchmarks/studies/soft_corner/soft_corner.py --out benchmarks/studies/soft_corner/soft_corner.json
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
import fom_convergence as fc  # noqa: E402

from oomech import provenance

CANDIDATE = dict(fc.SETTINGS["implicit2-ramp0.005-tol0.5-graded"][1])
VARIANTS = {
    "candidate, graded mesh": ("graded", CANDIDATE),
    "candidate, fine mesh": ("fine", CANDIDATE),
    "ramp steps delta 0.0025, graded": ("graded", CANDIDATE | {"max_delta_step": 0.0025}),
    "force tolerance 0.125 uN (0.5 scaled by the peaks 23.5 / 80 uN), graded": ("graded", CANDIDATE | {"force_tol": 0.125}),
}


def main(argv=None):

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default="all", help="comma-separated names (default all)")
    ap.add_argument("--out", default="benchmarks/studies/soft_corner/soft_corner.json")
    a = ap.parse_args(argv)
    names = list(VARIANTS) if a.variants == "all" else a.variants.split(",")
    ref, attrs = fc.load_reference("fast_soft_large", "compression", "relaxation")
    t, F_ref = ref[0], ref[1]
    peak = float(np.max(np.abs(F_ref)))
    rows = {}
    for name in names:
        mesh, tab = VARIANTS[name]
        ds, cpu = fc._run("compression", "relaxation", fc.POINTS["fast_soft_large"], mesh=mesh, solver=tab)
        dF = np.interp(t, ds.time.values, ds.force.values) - F_ref
        i = int(np.argmax(np.abs(dF)))
        st = ds.step_time.values
        rows[name] = fc._diff(fc._curves(ds), ref) | {
            "mesh": mesh, "solver": tab, "cpu_s": cpu, "steps": int(st.size - 1),
            "time_of_force_error_max_s": float(t[i]), "reference_force_there_uN": float(F_ref[i]),
            "steps_within_1_s_of_it": int(np.sum(np.abs(st - t[i]) < 1.0))}
        print(name, {k: v for k, v in rows[name].items() if k != "solver"}, flush=True)
    # the reference's own shape near its largest change of slope: a burst of fibre collapse
    # shows as a force drop while the platen still loads
    dFdt = np.gradient(F_ref, t)
    drops = t[(dFdt < 0) & (t < t[int(np.argmax(F_ref))])]
    provenance.write({"question": __doc__.splitlines()[0],
                   "reference": {"peak_force_uN": peak, "time_of_peak_s": float(t[int(np.argmax(F_ref))]),
                                 "force_falls_before_the_peak_at_s": [float(drops.min()), float(drops.max())]
                                 if drops.size else None,
                                 "time_error_estimate": json.loads(attrs["time_error_estimate"]),
                                 "mesh_error_estimate": json.loads(attrs["mesh_error_estimate"])},
                   "variants": rows}, a.out)


if __name__ == "__main__":
    main()
