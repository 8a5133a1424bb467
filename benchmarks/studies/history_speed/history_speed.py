"""Study: which forward pass should the history surrogate predict with?

Question: torch's GRU on padded batches, torch on packed sequences, or the compiled pass
(numba: each history over its own points, every layer and the read-out of a point in one
loop)? Timed on the committed size (oomech.surrogate.history.HistoryConfig) over the
history campaign's box and grid rule, seeded initial weights: one history (the paper's
316 s compression relaxation, 101 points) and 1000 histories drawn from the class (each
on its own grid), three members each, the medians of --repeats calls.

Run: python benchmarks/studies/history_speed/history_speed.py
         [--out benchmarks/studies/history_speed/history_speed.json]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from oomech import provenance

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from history_timing import model_for  # noqa: E402  (benchmarks/history_timing.py)


def main(argv=None):
    import torch

    from oomech import jit
    from oomech.fom import protocol
    from oomech.fom.histories import HistoryClass
    from oomech.surrogate import history as H

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spec", default="datasets/reference/histories/spec.toml")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default="benchmarks/studies/history_speed/history_speed.json")
    a = ap.parse_args(argv)
    model = model_for(a.spec)
    compiled = jit.module("oomech.surrogate._history_jit")
    hc = HistoryClass(**model.history_class)
    rng = np.random.default_rng(0)

    def batch(n):
        if n == 1:
            p = [protocol.relaxation(142.71)]
        else:
            p = [hc.draw(np.random.default_rng([1, i]), 140.0) for i in range(n)]
        ts = [model.grid_times(q) for q in p]
        seqs = H.Sequences(model.cases, rng.integers(0, len(model.cases), n), rng.uniform(-1, 1, (n, len(model.names))),
                           tuple(ts), tuple(q(t) for q, t in zip(p, ts)), tuple(np.zeros((t.size, 3)) for t in ts))
        X, _, M = H._padded(seqs, model.mean, model.sd)
        return X, M.sum(axis=1).astype(np.int64)

    rows = {}
    for n in (1, 1000):
        X, L = batch(n)

        def torch_padded():
            with torch.no_grad():
                return [net(torch.from_numpy(X)) for net in model._nets]

        def torch_packed():
            with torch.no_grad():
                xp = torch.nn.utils.rnn.pack_padded_sequence(torch.from_numpy(X), torch.from_numpy(L),
                                                             batch_first=True, enforce_sorted=False)
                return [net.out(torch.nn.utils.rnn.pad_packed_sequence(net.gru(xp)[0], batch_first=True)[0])
                        for net in model._nets]

        def compiled_pass():
            return [H._forward(compiled, w, X, L) for w in model._packed]

        ref = torch_padded()
        dev = max(float(np.max(np.abs(c[0, :L[0]] - r.numpy()[0, :L[0]])))
                  for c, r in zip(compiled_pass(), ref))
        for f in (torch_padded, torch_packed, compiled_pass):
            f()
            times = []
            for _ in range(a.repeats if n > 1 else 50):
                t0 = time.perf_counter()
                f()
                times.append(time.perf_counter() - t0)
            rows[f"{n} {f.__name__}"] = {"histories": n, "points_median": float(np.median(L)),
                                         "points_max": int(L.max()), "seconds_median": float(np.median(times))}
            print(f.__name__, n, rows[f"{n} {f.__name__}"], flush=True)
        rows[f"{n} compiled_minus_torch_max"] = dev
    provenance.write({"question": __doc__.splitlines()[0], "torch_threads": torch.get_num_threads(),
                      "results": rows}, a.out, argv)


if __name__ == "__main__":
    main()
