"""Jumps of FOM curves along a line in parameter space: the drained-surface switch.

The zona's outer surface drains (mu = 0) where it is free and is sealed where it touches a
platen. The FOM decides that per surface vertex once per step (a vertex found in contact at
a step's end is sealed from the next step on), so the time a vertex seals moves by whole
steps: where a parameter change carries a vertex's contact time across a step end, the
curves jump, even on a fixed step grid. This scans one parameter of one campaign sample on
a fine line (log spacing h), runs the FOM at each point with the campaign's steps and solver
table, and reports the first and second differences along the line: a smooth map has
second differences O(h^2) and of one sign pattern; a switch shows as isolated second
differences as large as the first.

    python benchmarks/seal_jumps.py --param t_zp --points 25 --out benchmarks/seal_jumps.json
"""
from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

import numpy as np

from oomech import provenance

log = logging.getLogger("seal_jumps")
sys.path.insert(0, str(Path(__file__).resolve().parent))
import step_jitter  # noqa: E402  (benchmarks/ is not a package)


def main(argv=None):

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/seal_jumps.json")
    step_jitter.sample_arguments(ap, "datasets/reference/gridded/spec.toml")
    ap.add_argument("--param", default="t_zp", help="the varied quantity scanned")
    ap.add_argument("--points", type=int, default=25)
    ap.add_argument("--h", type=float, default=2e-3, help="spacing in log-parameter")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    spec, task = step_jitter.sample_task(a)
    steps = dict(spec.steps) or None           # the campaign's step grid, else its adaptive control
    base = dict(task.values)
    if a.param not in base:
        raise SystemExit(f"--param: {a.param!r} is not varied by the spec (one of {sorted(base)})")
    offsets = (np.arange(a.points) - (a.points - 1) / 2) * a.h
    Y = {"force": [], "volume_zp": [], "outflow_zp": []}
    secs = []
    t_start = time.perf_counter()
    for i, o in enumerate(offsets):
        y, sec, _ = step_jitter._curves(spec, task, base | {a.param: base[a.param] * float(np.exp(o))}, steps)
        for q in Y:
            Y[q].append(y[q])
        secs.append(sec)
        eta = (time.perf_counter() - t_start) / (i + 1) * (a.points - i - 1)
        log.info("point %d/%d (%s = %.6g) in %.1f s, ETA %.0f s", i + 1, a.points, a.param,
                 base[a.param] * np.exp(o), sec, eta)
    F, Z, Q = (np.array(Y[q]) for q in ("force", "volume_zp", "outflow_zp"))
    peak = float(np.max(np.abs(F)))
    scale = {"force": 100.0 / peak, "volume_zp": 100.0, "outflow_zp": 1.0}
    res = {}
    for q, A in (("force", F), ("volume_zp", Z), ("outflow_zp", Q)):
        d1 = np.max(np.abs(np.diff(A, axis=0)), axis=1) * scale[q]          # per interval
        d2 = np.max(np.abs(np.diff(A, 2, axis=0)), axis=1) * scale[q]       # per interior point
        res[q] = {"first_difference_max_per_point": d1.tolist(),
                  "second_difference_max_per_point": d2.tolist(),
                  "second_over_median_first": (d2 / np.median(d1)).tolist()}
    out = {"spec": a.spec, "spec_hash": spec.hash,
           "sample": a.sample, "case": a.case, "protocol": spec.protocols[a.protocol].label,
           "param": a.param, "base_value": base[a.param], "h_log": a.h, "points": a.points,
           "units": {"force": "% of peak", "volume_zp": "pp", "outflow_zp": "um3"},
           "seconds_per_run": float(np.mean(secs)), "differences": res,
           "curves": {"offsets_log": offsets.tolist(),
                      "volume_zp_end_of_ramp_and_hold": [[float(z[np.argmax(f)]), float(z[-1])]
                                                         for z, f in zip(Z, F)]}}
    provenance.write(out, a.out)
    log.info("wrote %s", a.out)


if __name__ == "__main__":
    main()
