"""Campaign throughput: samples per hour on 1 and 2 Dask workers (coarse mesh).

Run: python benchmarks/campaign_throughput.py [--samples 8] [--out benchmarks/campaign_throughput.json]
Each sample is one compression relaxation (ramp to delta = 0.3 at 20 um/s, 10 s hold) with c0
sampled; both runs start from an empty folder, cluster start-up included.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from oomech import provenance

SPEC = """
[campaign]
name = "throughput"
samples = {n}
sampler = "sobol"
seed = 0
mesh = "coarse"
cases = ["compression"]
protocols = []

[[protocol]]
kind = "relaxation"
rate = 20.0
delta = 0.3
hold = 10.0

[vary.c0]
low = 1.0e4
high = 2.5e4
scale = "log"
"""


def run(n, workers):
    from oomech.datasets import campaign, spec

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "spec.toml"
        p.write_text(SPEC.format(n=n))
        s = spec.load(p)
        t0 = time.perf_counter()
        campaign.generate(s, Path(d) / "out", workers=workers)
        return time.perf_counter() - t0


def main():

    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--out", default="benchmarks/campaign_throughput.json")
    a = ap.parse_args()
    t1 = run(a.samples, 1)
    t2 = run(a.samples, 2)
    res = {"samples": a.samples,
           "wall_1_worker_s": t1, "wall_2_workers_s": t2,
           "samples_per_hour_1": 3600 * a.samples / t1, "samples_per_hour_2": 3600 * a.samples / t2,
           "parallel_efficiency_2": t1 / (2 * t2)}
    provenance.write(res, a.out)
    print(f"{res['samples_per_hour_1']:.0f} samples/h on 1 worker, {res['samples_per_hour_2']:.0f} on 2 "
          f"(efficiency {100 * res['parallel_efficiency_2']:.0f} %)")


if __name__ == "__main__":
    main()
