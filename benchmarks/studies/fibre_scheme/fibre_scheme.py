"""Study (2026-12-22): how much of the FOM's time error is the fibre update's lagged factor?

Question: at the same FE steps, how far from a fine fibre integration are the lagged
update (X = exp(-beta (1/s - 1)) at the start of each sub-step, the committed campaigns')
and the implicit one (X at the end: backward Euler in w = 1/X), at 1-8 sub-steps?

Method: the coarse compression relaxation (Table 1) on the default step control's grid;
every run on that grid, so the FE time discretisation is the same and only the fibre
update differs; reference: the implicit update with 32 sub-steps per step. Errors on the
10 Hz output: max |dF| / F_peak (%), max |dV_ZP| (pp); CPU time per run.

    python benchmarks/studies/fibre_scheme/fibre_scheme.py --out benchmarks/studies/fibre_scheme/fibre_scheme.json
"""
from __future__ import annotations

import argparse
import logging
import time

import numpy as np

from oomech import provenance


def main(argv=None):
    from oomech import tolerances
    from oomech.fom.simulate import simulate

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="compression")
    ap.add_argument("--protocol", default="relaxation")
    ap.add_argument("--mesh", default="coarse")
    ap.add_argument("--ref-substeps", type=int, default=32)
    ap.add_argument("--out", default="benchmarks/studies/fibre_scheme/fibre_scheme.json")
    a = ap.parse_args(argv)
    logging.getLogger("skfem").setLevel(logging.WARNING)
    with tolerances.override(viscous_scheme="lagged"):
        grid = simulate(a.case, a.protocol, mesh=a.mesh).step_time.values[1:]

    def run(scheme, m):
        t0 = time.process_time()
        with tolerances.override(viscous_scheme=scheme):
            ds = simulate(a.case, a.protocol, mesh=a.mesh, solver={"viscous_substeps": m}, step_times=grid)
        return ds, time.process_time() - t0

    ref, cpu_ref = run("implicit", a.ref_substeps)
    peak = float(np.abs(ref.force.values).max())
    rows = {}
    for scheme, m in [("lagged", 1), ("lagged", 8), ("implicit", 1), ("implicit", 2), ("implicit", 4),
                      ("implicit", 8)]:
        ds, cpu = run(scheme, m)
        rows[f"{scheme}_{m}"] = {
            "scheme": scheme, "viscous_substeps": m, "cpu_s": cpu, "status": ds.attrs["status"],
            "force_error_max_pct": float(100 * np.abs(ds.force.values - ref.force.values).max() / peak),
            "volume_zp_error_max_pp": float(100 * np.abs(ds.volume_zp.values - ref.volume_zp.values).max()),
            "newton_iterations_per_step": float(ds.attrs["newton_iterations_per_step"])}
        print(f"{scheme:8s} m={m}: {rows[f'{scheme}_{m}']}", flush=True)
    provenance.write({"question": __doc__.splitlines()[0], "case": a.case, "protocol": a.protocol,
                   "mesh": a.mesh, "steps": int(grid.size), "reference": {"scheme": "implicit",
                   "viscous_substeps": a.ref_substeps, "cpu_s": cpu_ref}, "runs": rows}, a.out)


if __name__ == "__main__":
    main()
