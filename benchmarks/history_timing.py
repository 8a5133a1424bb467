"""Time per prediction of the history surrogate (issue 49, goal: one 300 s history in
<= 5 ms, 10^4 histories in <= 10 s on CPU).

Run: python benchmarks/history_timing.py [--spec datasets/reference/histories/spec.toml]
         [--histories 10000] [--batch 1000] [--repeats 20] [--many-repeats 3] [--threads 0]
         [--out benchmarks/history_timing.json]

The model is the committed architecture (oomech.surrogate.history.HistoryConfig: 3 GRU
members, 2 layers of 64) over the spec's input box, cases and output-grid rule, with
seeded initial weights: the time of a forward pass does not depend on the weights' values,
so the numbers hold for a trained model of the same size. Timed: ``simulate(...,
model="history")`` of the paper's compression relaxation (316 s at D = 142.71 um: a ramp
and a 300 s hold), the whole call from parameters to the run Dataset (median of
``--repeats`` after one warm-up call); and ``HistoryModel.predict`` of ``--histories``
histories drawn from the spec's class at inputs drawn in its box, in batches of
``--batch`` (the histories' own grids, padded within a batch), ``--many-repeats`` times
after a warm-up batch (median and all kept: this machine's times vary by 10-20 %). ``--threads``: torch's intra-op threads (0: torch's default).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np

from oomech import provenance


def model_for(spec_path, config=None):
    """An untrained HistoryModel of ``config`` (default HistoryConfig) over the spec's
    box, cases, history class and output grid."""
    from oomech.datasets import spec as spec_mod
    from oomech.surrogate import history as H
    from oomech.surrogate.curves import box_of

    s = spec_mod.load(spec_path)
    (ps,) = s.protocols
    rule = s.grid_rule()
    grid = {k: getattr(rule, k) for k in ("rate", "min_points", "hold_points", "hold_first")}
    return H.untrained(s.cases, box_of(s.as_dict()), config or H.HistoryConfig(),
                       {k: v for k, v in ps.options if k != "seed"}, grid)


def main(argv=None):
    import torch

    from oomech.api import simulate
    from oomech.fom import protocol
    from oomech.fom.histories import HistoryClass
    from oomech.surrogate import history as H

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spec", default="datasets/reference/histories/spec.toml")
    ap.add_argument("--histories", type=int, default=10000)
    ap.add_argument("--batch", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--many-repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--out", default="benchmarks/history_timing.json")
    a = ap.parse_args(argv)
    if a.threads:
        torch.set_num_threads(a.threads)
    model = model_for(a.spec)
    rng = np.random.default_rng(0)
    # one history: the paper's compression relaxation through the public call
    prot = protocol.relaxation(142.71)
    simulate("compression", prot, {}, model="history", history=model)
    one = []
    for _ in range(a.repeats):
        t0 = time.perf_counter()
        ds = simulate("compression", prot, {}, model="history", history=model)
        one.append(time.perf_counter() - t0)
    points_one = int(ds.step_time.size)
    # many histories, drawn from the class at inputs in the box
    hc = HistoryClass(**model.history_class)
    U = rng.uniform(-1.0, 1.0, (a.histories, len(model.names)))
    X = model.box.from_unit(U)
    Dcol = list(model.names).index("D")
    ts, dl = [], []
    for i in range(a.histories):
        p = hc.draw(np.random.default_rng([1, i]), float(X[i, Dcol]))
        t = model.grid_times(p)
        ts.append(t)
        dl.append(p(t))
    case = rng.integers(0, len(model.cases), a.histories)

    def batch(lo, hi):
        idx = range(lo, hi)
        return H.Sequences(model.cases, case[lo:hi], U[lo:hi], tuple(ts[i] for i in idx),
                           tuple(dl[i] for i in idx), tuple(np.zeros((ts[i].size, 3)) for i in idx))
    model.predict(batch(0, min(a.batch, a.histories)))
    many = []
    for _ in range(a.many_repeats):
        t0 = time.perf_counter()
        for lo in range(0, a.histories, a.batch):
            model.predict(batch(lo, min(lo + a.batch, a.histories)))
        many.append(time.perf_counter() - t0)
    points = np.array([t.size for t in ts])
    durations = np.array([t[-1] for t in ts])
    result = {"question": "time per prediction of the history surrogate (goal: one 300 s history <= 5 ms, "
                          "10^4 histories <= 10 s)",
              "config": dataclasses.asdict(model.config), "inputs": list(model.names), "cases": list(model.cases),
              "torch_threads": torch.get_num_threads(),
              "one_history": {"protocol": "compression relaxation (paper), D = 142.71 um", "duration_s": float(prot.duration),
                              "points": points_one, "seconds_median": float(np.median(one)),
                              "seconds_min": float(np.min(one)), "repeats": a.repeats,
                              "what": "simulate(model='history'): parameters to run Dataset"},
              "many_histories": {"histories": a.histories, "batch": a.batch, "seconds": float(np.median(many)),
                                 "seconds_each": many,
                                 "points_median": float(np.median(points)), "points_max": int(points.max()),
                                 "duration_median_s": float(np.median(durations)),
                                 "what": "HistoryModel.predict, drawn class histories on their own grids"}}
    provenance.write(result, a.out, argv)
    print(json.dumps({k: result[k] for k in ("one_history", "many_histories")}, indent=1))


if __name__ == "__main__":
    main()
