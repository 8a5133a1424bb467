"""Adaptive enrichment against uniform growth at an equal number of added samples.

Every arm adds K training samples to the gridded campaign's 308 and keeps its validation
and test splits (so all are scored on the same 76 held-out samples), with the committed
model's settings (5 members of 5 x 256, 6000 epochs, seed 0):
  uniform: the first K new training samples of the grown Sobol design (gridded_1024);
  spread:  the first K samples of datasets/reference/gridded_enriched, picked greedily
           where the committed surrogate's ZP spread is largest
           ('oomech dataset enrich', --acquisition spread);
  error:   the first K samples of datasets/reference/gridded_error, drawn with a density
           ~ (ZP error predicted from the committed surrogate's training errors)^6
           ('oomech dataset enrich --acquisition error --power 6').
Each model (and the committed one, K = 0) is scored on the 76 held-out samples: per sample
the largest ZP volume error over the four protocols (pp, ensemble mean); how many are above
the goal, their median and maximum; the rank correlation of the largest spread with it; and
the same in four bins of r = (u_c_fd - u_c_f) / 2 (unit coordinates in [-1, 1]), the
direction along which the committed model's errors grow. Also scored on the grown design's
new validation and test samples (uniform, held out by every arm).
Results already in --out for arms not run this time are kept.

Run: python benchmarks/enrichment_vs_uniform.py [--k 32] [--which uniform spread error]
         [--models-dir out/enrichment] [--out benchmarks/enrichment_vs_uniform.json]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from oomech import provenance

BASE = "datasets/reference/gridded/run/campaign.nc"
BASE_MODEL = "datasets/reference/gridded/surrogate.npz"
GROWN = "datasets/reference/gridded_1024/run/campaign.nc"
ARMS = {"spread": "datasets/reference/gridded_enriched/run/campaign.nc",
        "error": "datasets/reference/gridded_error/run/campaign.nc"}
R_EDGES = (-0.5, 0.0, 0.5)           # bins of r in [-1, 1]
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))     # surrogate_error_map beside it


def held_out_scores(model, held, goal) -> dict:
    from scipy.stats import spearmanr
    from surrogate_error_map import zp_maxima

    e, s, _ = zp_maxima(model, held)
    U = model.box.to_unit(held.X)
    names = list(model.box.names)
    r = 0.5 * (U[:, names.index("c_fd")] - U[:, names.index("c_f")])
    b = np.digitize(r, R_EDGES)
    bins = [{"r": [lo, hi], "samples": int(np.sum(b == i)),
             "above_goal": int(np.sum(e[b == i] > goal)),
             "mean_pp": float(e[b == i].mean()) if np.any(b == i) else None,
             "max_pp": float(e[b == i].max()) if np.any(b == i) else None}
            for i, (lo, hi) in enumerate(zip((-1.0,) + R_EDGES, R_EDGES + (1.0,)))]
    return {"held_out_samples": int(e.size), "held_out_above_goal": int(np.sum(e > goal)),
            "held_out_median_pp": float(np.median(e)), "held_out_max_pp": float(e.max()),
            "spread_vs_error_spearman": float(spearmanr(s, e).statistic), "by_r": bins}


def main(argv=None):
    import torch

    from oomech.datasets import store
    from oomech.surrogate import curves, modelfile, network, train

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--k", type=int, default=32)
    ap.add_argument("--which", nargs="+", default=["uniform", "spread", "error"], choices=["uniform", *ARMS])
    ap.add_argument("--goal", type=float, default=0.3, help="ZP volume max error goal, pp")
    ap.add_argument("--models-dir", dest="models_dir", default="out/enrichment")
    ap.add_argument("--out", default="benchmarks/enrichment_vs_uniform.json")
    a = ap.parse_args(argv)
    base = curves.from_campaign(store.open_campaign(BASE))
    held = base.subset(base.split != "train")
    grown = curves.from_campaign(store.open_campaign(GROWN))
    new_held = grown.subset((grown.sample >= 384) & (grown.split != "train"))
    extras = {"uniform": grown.subset((grown.sample >= 384) & (grown.split == "train"))}
    extras |= {n: curves.from_campaign(store.open_campaign(ARMS[n])) for n in a.which if n in ARMS}
    opts = train.TrainOptions(config=network.TrainConfig(members=5, hidden=(256,) * 5, max_epochs=6000, seed=0))
    old = json.loads(Path(a.out).read_text()) if Path(a.out).exists() else {}
    if old.get("k", a.k) != a.k:
        old = {}
    out = {"k": a.k, "goal_pp": a.goal, "base_train": int(np.sum(base.split == "train")),
           "new_held_out": int(new_held.n), "committed_model_308": held_out_scores(modelfile.load(BASE_MODEL), held, a.goal),
           "models": old.get("models", {})}
    for name in a.which:
        extra = extras[name].subset(np.arange(extras[name].n) < a.k)
        if extra.n < a.k:
            raise SystemExit(f"{name}: only {extra.n} complete samples, need {a.k}")
        t0 = time.perf_counter()
        tr = train.train(curves.combine(base, extra), opts)
        path = Path(a.models_dir) / f"{name}{a.k}.npz"
        modelfile.save(tr.model, path)
        res = {"model": str(path), "n_train": tr.model.meta["n_train"], "seconds": time.perf_counter() - t0,
               "threads": int(torch.get_num_threads()),
               "test_zp_max_pp": tr.test["volume_zp_max_error_pp"],
               "validation_zp_max_pp": tr.validation["volume_zp_max_error_pp"],
               "test_force_nrmse": tr.test["force_nrmse"], "test_force_max": tr.test["force_max_error"],
               "new_held_out_zp_max_pp": train.evaluate(tr.model, new_held)["volume_zp_max_error_pp"],
               "error_map": held_out_scores(tr.model, held, a.goal)}
        out["models"][name] = res
        provenance.write(out, a.out)
        em = res["error_map"]
        print(f"{name}{a.k}: {em['held_out_above_goal']} of {em['held_out_samples']} above {a.goal} pp, median "
              f"{em['held_out_median_pp']:.3f}, max {em['held_out_max_pp']:.3f}; by r: "
              + ", ".join(f"{b['above_goal']}/{b['samples']}" for b in em["by_r"]), flush=True)
    provenance.write(out, a.out)


if __name__ == "__main__":
    main()
