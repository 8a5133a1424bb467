"""Throughput of the ZP law: stress + algorithmic tangent + viscous update (N = 32).

Run: python benchmarks/material_throughput.py [--points 100000] [--out benchmarks/material_throughput.json]
Writes quadrature points per second for the full and the paired (axisymmetric) fibre set.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from oomech import provenance
from oomech.fom import fibres, zona
from oomech.fom.parameters import Parameters


def states(n, fam, seed=0):
    rng = np.random.default_rng(seed)
    R, Z = rng.uniform(1, 70, n), rng.uniform(-70, 70, n)
    frame = fibres.spherical_frame_axisym(R, Z)
    M = fibres.fibre_directions(fibres.inclination(rng.uniform(0, 1, n)), frame, fam)
    F = np.zeros((n, 3, 3))
    F[:, :2, :2] = np.eye(2) + 0.08 * rng.standard_normal((n, 2, 2))
    F[:, 2, 2] = rng.uniform(0.9, 1.15, n)
    s = rng.uniform(0.995, 1.0, (n, fam.n))
    return F, M, s


def run(n, repeats=3):
    law = zona.from_params(Parameters().solver())
    out = {}
    for label, paired in (("full_N32", False), ("paired_N32", True)):
        fam = fibres.fibre_families(32, paired=paired)
        F, M, s = states(n, fam)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            R = law.response(F, M, fam, s, 0.1)
            times.append(time.perf_counter() - t0)
        t = min(times)
        out[label] = {"points": n, "seconds": t, "points_per_second": n / t,
                      "converged_fraction": float(R.converged.mean()), "update_iterations": R.iterations}
    out["numpy"] = np.__version__          # commit, machine, python: the provenance record
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=100_000)
    ap.add_argument("--out", default="benchmarks/material_throughput.json")
    args = ap.parse_args()
    res = run(args.points)
    provenance.write(res, args.out)
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
