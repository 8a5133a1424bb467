"""Where in time does the campaign's step grid leave its error on a relaxation, and which
grid of fewer steps leaves less?

Runs one relaxation reference's curve (benchmarks/fom_convergence/) on variants of the
campaign's fixed step grid (setting grid240s120h80-graded-layers of
benchmarks/fom_convergence.py, each variant a set of datasets.grid.GridRule keys replacing
its own) and writes, per variant, the steps, the CPU time, the largest force error (% of
the peak force) and ZP volume error (pp) with the times they occur, and the signed force
error at times around the end of the ramp (16.3 s at the reference diameter) and the
start of the hold. One JSON line a run, appended (rerun to add variants).

    python benchmarks/studies/step_grid_ends/step_grid_ends.py table1 compression relaxation \\
        '{"r120": {"min_points": 120}, "h120f0.01": {"hold_points": 120, "hold_first": 0.01}}'
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))
import fom_convergence as fc  # noqa: E402

BASE = "grid240s120h80-graded-layers"
TIMES = (10, 14, 15, 16, 17, 18, 20, 25, 40, 100, 300)


def run(point, case, protocol, name, rule, out=HERE / "step_grid_ends.jsonl"):
    from oomech.datasets import grid
    from oomech.fom import protocol as protocol_mod
    (t, Fr, Vr, _), _ = fc.load_reference(point, case, protocol)
    prot = protocol_mod.named(protocol, fc._split(fc.POINTS[point])[1].D)
    steps = grid.times(prot, grid.unit_nodes(prot, grid.GridRule(**(fc.STEP_RULES[BASE] | rule))))
    ds, cpu = fc._run(case, protocol, fc.POINTS[point], mesh=fc.STEP_MESH[BASE], step_times=steps)
    e = 100 * (np.interp(t, ds.time.values, ds.force.values) - Fr) / np.max(np.abs(Fr))
    ev = 100 * (np.interp(t, ds.time.values, ds.volume_zp.values) - Vr)
    i, j = int(np.argmax(np.abs(e))), int(np.argmax(np.abs(ev)))
    row = {"name": name, "point": point, "curve": f"{case}_{protocol}", "rule": rule, "steps": int(steps.size - 1),
           "cpu_s": round(cpu, 1), "force_error_max_pct": round(float(abs(e[i])), 3), "t_force_max_s": float(t[i]),
           "volume_zp_error_max_pp": round(float(abs(ev[j])), 3), "t_volume_max_s": float(t[j]),
           "force_error_at_pct": {f"{s:g}": round(float(np.interp(s, t, e)), 3) for s in TIMES if s <= t[-1]}}
    with open(out, "a") as fh:
        fh.write(json.dumps(row) + "\n")
    print(json.dumps(row), flush=True)
    return row


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    point, case, protocol, rules = argv[0], argv[1], argv[2], json.loads(argv[3])
    for name, rule in rules.items():
        run(point, case, protocol, name, rule)


if __name__ == "__main__":
    main()
