"""Study (2026-12-22): does a second-order time integrator (variable-step BDF2) remove the
FOM's time error?

The coarse compression relaxation (Table 1, the ramp and the first 30 s of the hold), the
adaptive grid of the implicit fibre update bisected twice; for backward Euler and BDF2, with
the paper's viscous fibres and with elastic ones (nu = inf: a poroelastic consolidation),
the max differences of the force (% of the peak) and ZP volume (pp) between successive
grids on the 10 Hz output past the ramp's end, their ratio (4: second order, 2: first),
and where the largest falls.

    python benchmarks/studies/time_scheme/time_scheme.py --out benchmarks/studies/time_scheme/time_scheme.json
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from oomech import provenance


def main(argv=None):
    from oomech.fom import protocol
    from oomech.fom.parameters import Parameters
    from oomech.fom.simulate import simulate
    from oomech.fom.solver import bisected

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hold", type=float, default=30.0)
    ap.add_argument("--out", default="benchmarks/studies/time_scheme/time_scheme.json")
    a = ap.parse_args(argv)
    base = protocol.relaxation(142.71)
    prot = protocol.Protocol("r", [0.0, base.times[1], base.times[1] + a.hold], base.delta)
    grid0 = simulate("compression", prot, mesh="coarse", solver={"viscous_scheme": "implicit"}).step_time.values[1:]
    rows = {}
    for fibres, params in (("viscous (Table 1)", {}), ("elastic (nu = inf)", {"nu": float("inf")})):
        for scheme in ("backward_euler", "bdf2"):
            runs, cpu, grid = [], [], grid0
            for _ in range(3):
                t0 = time.process_time()
                runs.append(simulate("compression", prot, Parameters(params), mesh="coarse",
                                     solver={"viscous_scheme": "implicit", "time_scheme": scheme}, step_times=grid))
                cpu.append(time.process_time() - t0)
                grid = bisected(grid)
            t = runs[-1].time.values
            t = t[t > base.times[1] + 0.5]
            F = [np.interp(t, r.time.values, r.force.values) for r in runs]
            V = [np.interp(t, r.time.values, r.volume_zp.values) for r in runs]
            peak = float(np.max(runs[-1].force.values))
            dF = [100 * float(np.max(np.abs(F[k] - F[k + 1]))) / peak for k in (0, 1)]
            dV = [100 * float(np.max(np.abs(V[k] - V[k + 1]))) for k in (0, 1)]
            where = [float(t[int(np.argmax(np.abs(F[k] - F[k + 1])))]) for k in (0, 1)]
            rows[f"{fibres}, {scheme}"] = {
                "steps": [int(grid0.size * 2 ** k) for k in range(3)], "cpu_s": cpu,
                "force_difference_max_pct": dF, "volume_zp_difference_max_pp": dV,
                "force_ratio": dF[0] / dF[1], "volume_zp_ratio": dV[0] / dV[1], "force_difference_at_s": where}
            print(f"{fibres:20s} {scheme:15s} dF {dF[0]:.4f} {dF[1]:.4f} % (ratio {dF[0] / dF[1]:.2f})  "
                  f"dV {dV[0]:.4f} {dV[1]:.4f} pp (ratio {dV[0] / dV[1]:.2f})  at t = {where}", flush=True)
    provenance.write({"question": __doc__.splitlines()[0],
                   "ramp_end_s": float(base.times[1]), "hold_s": a.hold, "results": rows}, a.out)


if __name__ == "__main__":
    main()
