"""Study (2026-12-22): which step settings bring the FOM's time error below 1 % / 0.3 pp?

The coarse compression relaxation (Table 1). Time reference: the implicit fibre update
(2 sub-steps) on the default step grid bisected 2, 3 and 4 times, Richardson-extrapolated
twice (as benchmarks/fom_convergence.py does on the default mesh); its remaining error is
estimated as a third of the two extrapolations' difference. Each setting runs adaptively;
errors on the 10 Hz output, CPU time per run.

    python benchmarks/studies/time_settings/time_settings.py --out benchmarks/studies/time_settings/time_settings.json
"""
from __future__ import annotations

import argparse
import logging
import time

import numpy as np

from oomech import provenance

SETTINGS = {
    "lagged m1 (the default)": {"viscous_scheme": "lagged", "viscous_substeps": 1},
    "lagged ACCURATE": {"viscous_scheme": "lagged", "viscous_substeps": 8, "force_tol": 0.5, "volume_tol": 5e-4},
    "implicit m1": {"viscous_scheme": "implicit", "viscous_substeps": 1},
    "implicit m2": {"viscous_scheme": "implicit", "viscous_substeps": 2},
    "implicit m2 tol 0.5": {"viscous_scheme": "implicit", "viscous_substeps": 2, "force_tol": 0.5, "volume_tol": 5e-4},
    "implicit m2 tol 0.2": {"viscous_scheme": "implicit", "viscous_substeps": 2, "force_tol": 0.2, "volume_tol": 2e-4},
    "implicit m4 tol 0.2": {"viscous_scheme": "implicit", "viscous_substeps": 4, "force_tol": 0.2, "volume_tol": 2e-4},
    "implicit m2 tol 0.1": {"viscous_scheme": "implicit", "viscous_substeps": 2, "force_tol": 0.1, "volume_tol": 1e-4},
}


def main(argv=None):
    from oomech.fom.simulate import simulate
    from oomech.fom.solver import bisected

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="compression")
    ap.add_argument("--protocol", default="relaxation")
    ap.add_argument("--mesh", default="coarse")
    ap.add_argument("--out", default="benchmarks/studies/time_settings/time_settings.json")
    a = ap.parse_args(argv)
    logging.getLogger("skfem").setLevel(logging.WARNING)
    ref_tab = {"viscous_scheme": "implicit", "viscous_substeps": 2}

    def run(tab, steps=None):
        t0 = time.process_time()
        ds = simulate(a.case, a.protocol, mesh=a.mesh, solver=tab, step_times=steps)
        return ds, time.process_time() - t0

    grid = run(ref_tab)[0].step_time.values[1:]
    grid = bisected(bisected(grid))
    levels, cpu_ref = [], 0.0
    for _ in range(3):
        ds, c = run(ref_tab, grid)
        levels.append(ds)
        cpu_ref += c
        grid = bisected(grid)
    t = levels[0].time.values
    F = [lv.force.values for lv in levels]
    V = [lv.volume_zp.values for lv in levels]
    RF, RV = [2 * F[k + 1] - F[k] for k in (0, 1)], [2 * V[k + 1] - V[k] for k in (0, 1)]
    peak = float(np.abs(RF[1]).max())
    est = {"force_error_max_pct": float(100 * np.abs(RF[1] - RF[0]).max() / peak / 3),
           "volume_zp_error_max_pp": float(100 * np.abs(RV[1] - RV[0]).max() / 3)}
    print("reference", [lv.step_time.size - 1 for lv in levels], est, flush=True)
    rows = {}
    for name, tab in SETTINGS.items():
        ds, c = run(tab)
        dF = np.interp(t, ds.time.values, ds.force.values) - RF[1]
        dV = np.interp(t, ds.time.values, ds.volume_zp.values) - RV[1]
        rows[name] = {"solver": tab, "steps": int(ds.step_time.size - 1), "cpu_s": c, "status": ds.attrs["status"],
                      "force_error_max_pct": float(100 * np.abs(dF).max() / peak),
                      "time_of_force_error_max_s": float(t[int(np.argmax(np.abs(dF)))]),
                      "volume_zp_error_max_pp": float(100 * np.abs(dV).max())}
        print(name, rows[name], flush=True)
    provenance.write({"question": __doc__.splitlines()[0], "case": a.case, "protocol": a.protocol,
                   "mesh": a.mesh, "reference": {"solver": ref_tab, "steps": [int(lv.step_time.size - 1) for lv in levels],
                                                 "cpu_s": cpu_ref, "error_estimate": est}, "settings": rows}, a.out)


if __name__ == "__main__":
    main()
