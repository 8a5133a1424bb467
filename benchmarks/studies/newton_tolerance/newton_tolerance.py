"""Study (2026-12-23): how tight must the FE Newton iteration be?

Question: the FE step's Newton tolerance (``oomech.tolerances.newton_rtol``, relative to
the internal-force scale) was 1e-9. How far do the curves move, and how much CPU time
does a looser tolerance save?

One run per tolerance, in this process, of the compression relaxation (Table 1) on the
``graded`` mesh with the candidate defaults of issue 45 (implicit fibre update, 2
sub-steps, ramp steps of delta 0.005, the local-error control). Each curve is compared
on the 10 Hz output with the run at the tightest tolerance. The runs alternate over
``--repeats`` rounds and the least CPU time of each is kept (this machine's times vary by
about 15 % from run to run); the Newton iteration counts are exact.

    python benchmarks/studies/newton_tolerance/newton_tolerance.py --out benchmarks/studies/newton_tolerance/newton_tolerance.json
"""
from __future__ import annotations

import argparse
import logging
import time

import numpy as np

from oomech import provenance

SOLVER = {"viscous_scheme": "implicit", "viscous_substeps": 2, "max_delta_step": 0.005, "force_tol": 0.5,
          "volume_tol": 5e-4}


def main(argv=None):
    from oomech import tolerances
    from oomech.fom.simulate import simulate

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tolerances", default="1e-9,1e-7,1e-6,1e-5", help="newton_rtol values, tightest first")
    ap.add_argument("--mesh", default="graded")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/studies/newton_tolerance/newton_tolerance.json")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    simulate("compression", "relaxation", mesh="coarse")          # compile the point loops first
    rows, ref = {}, None
    for _ in range(a.repeats):
        for rtol in (float(v) for v in a.tolerances.split(",")):
            with tolerances.override(newton_rtol=rtol):
                t0 = time.process_time()
                ds = simulate("compression", "relaxation", mesh=a.mesh, solver=SOLVER)
                cpu = time.process_time() - t0
            F, V = ds.force.values, ds.volume_zp.values
            if ref is None:
                ref = (F, V)
            key = f"{rtol:g}"
            if key in rows:
                rows[key]["cpu_s"] = min(rows[key]["cpu_s"], cpu)
                continue
            rows[key] = {"cpu_s": cpu, "steps": int(ds.attrs["n_steps"]),
                         "newton_iterations_per_step": float(ds.attrs["newton_iterations_per_step"]),
                         "force_change_max_pct": float(100 * np.max(np.abs(F - ref[0])) / np.max(np.abs(ref[0]))),
                         "volume_zp_change_max_pp": float(100 * np.max(np.abs(V - ref[1])))}
            print(key, rows[key], flush=True)
    first = next(iter(rows.values()))
    for r in rows.values():
        r["cpu_ratio"] = r["cpu_s"] / first["cpu_s"]
    provenance.write({"question": __doc__.splitlines()[0],
                   "case": "compression", "protocol": "relaxation", "mesh": a.mesh, "solver": SOLVER,
                   "compared_with": next(iter(rows)), "repeats": a.repeats, "tolerances": rows}, a.out)


if __name__ == "__main__":
    main()
