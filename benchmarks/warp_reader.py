"""The warped read, numpy (warp.Reader) against compiled (warp.CompiledReader), in one
process: the warped blocks' grids of a saved model, random curves and logits, medians of
interleaved rounds, in one thread.

Run: python benchmarks/warp_reader.py [--model datasets/reference/gridded/surrogate_rwarp8.npz]
         [--rows 5,120,600] [--rounds 20] [--calls 20] [--out benchmarks/warp_reader.json]
5 rows are one prediction's members; 120 is the chunk that Surrogate._warped reads at a
time for that model's 1064 warped points.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from oomech import provenance


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="datasets/reference/gridded/surrogate_rwarp8.npz")
    ap.add_argument("--rows", default="5,120,600")
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--calls", type=int, default=20, help="calls per round")
    ap.add_argument("--out", default="benchmarks/warp_reader.json")
    a = ap.parse_args(argv)
    rows = [int(r) for r in a.rows.split(",")]
    if a.rounds < 1 or a.calls < 1 or min(rows) < 1:
        ap.error(f"--rounds, --calls and --rows must be integers >= 1, got {a.rounds}, {a.calls}, {a.rows}")

    from threadpoolctl import threadpool_limits

    from oomech.surrogate import modelfile, warp

    if warp.compiled() is None:
        ap.error("numba is not available (or OOMECH_NO_JIT is set): nothing to compare")
    m = modelfile.load(a.model)
    _, grids, lcols, _ = m._warp_plan
    rng = np.random.default_rng(0)
    results = []
    for dt in (np.float32, np.float64):
        for n in rows:
            readers = {"numpy": warp.Reader(n, grids, m.warp_knots, dt),
                       "compiled": warp.CompiledReader(n, grids, m.warp_knots, dt)}
            curves = rng.standard_normal(readers["numpy"].curves(n).shape).cumsum(axis=1) * 0.1
            L = 2.0 * rng.standard_normal((n, lcols.size)).astype(dt)
            for r in readers.values():
                r.curves(n)[:] = curves
            ref, got = readers["numpy"](L).copy(), readers["compiled"](L).copy()
            times = {k: [] for k in readers}
            with threadpool_limits(1):
                for _ in range(a.rounds):
                    for k, r in readers.items():
                        t0 = time.perf_counter()
                        for _ in range(a.calls):
                            r(L)
                        times[k].append((time.perf_counter() - t0) / a.calls)
            med = {k: float(np.median(v)) for k, v in times.items()}
            results.append({"dtype": np.dtype(dt).name, "rows": n, "points": int(ref.shape[1]),
                            "seconds_numpy": med["numpy"], "seconds_compiled": med["compiled"],
                            "speedup": med["numpy"] / med["compiled"],
                            "max_abs_difference": float(np.abs(ref - got).max()),
                            "seconds_numpy_rounds": times["numpy"], "seconds_compiled_rounds": times["compiled"]})
            print(f"{np.dtype(dt).name} {n:4d} rows: numpy {1e6 * med['numpy']:.1f} us, "
                  f"compiled {1e6 * med['compiled']:.1f} us, x{med['numpy'] / med['compiled']:.2f}", flush=True)
    provenance.write({"model": a.model, "grids": [[list(bp), P] for bp, P in grids], "knots": m.warp_knots,
                   "rounds": a.rounds, "calls_per_round": a.calls, "results": results}, a.out)


if __name__ == "__main__":
    main()
