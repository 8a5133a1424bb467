"""Adaptive enrichment against uniform growth at an equal number of added samples.

Both models add K training samples to the gridded campaign's 308 and keep its validation
and test splits (so both are scored on the same held-out samples), with the committed
model's settings (5 members of 5 x 256, 6000 epochs, seed 0):
  uniform:  the first K new training samples of the grown Sobol design (gridded_1024);
  enriched: the first K samples of datasets/reference/gridded_enriched (picked by
            'oomech dataset enrich' where the committed surrogate's ZP spread is largest).
Also scored on the grown design's new validation and test samples (uniform, held out by
both). Then compare the two with benchmarks/surrogate_error_map.py --model MODEL.

Run: python benchmarks/enrichment_vs_uniform.py [--k 32] [--which uniform enriched]
         [--models-dir out/enrichment] [--out benchmarks/enrichment_vs_uniform.json]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

BASE = "datasets/reference/gridded/run/campaign.nc"
GROWN = "datasets/reference/gridded_1024/run/campaign.nc"
ENRICHED = "datasets/reference/gridded_enriched/run/campaign.nc"


def main(argv=None):
    from oomech.datasets import store
    from oomech.io import write_json
    from oomech.surrogate import curves, modelfile, network, train

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--k", type=int, default=32)
    ap.add_argument("--which", nargs="+", default=["uniform", "enriched"], choices=["uniform", "enriched"])
    ap.add_argument("--models-dir", dest="models_dir", default="out/enrichment")
    ap.add_argument("--out", default="benchmarks/enrichment_vs_uniform.json")
    a = ap.parse_args(argv)
    base = curves.from_campaign(store.open_campaign(BASE))
    grown = curves.from_campaign(store.open_campaign(GROWN))
    new_held = grown.subset((grown.sample >= 384) & (grown.split != "train"))
    extras = {"uniform": grown.subset((grown.sample >= 384) & (grown.split == "train"))}
    if "enriched" in a.which:
        extras["enriched"] = curves.from_campaign(store.open_campaign(ENRICHED))
    opts = train.TrainOptions(config=network.TrainConfig(members=5, hidden=(256,) * 5, max_epochs=6000, seed=0))
    out = {"k": a.k, "base_train": int(np.sum(base.split == "train")), "new_held_out": int(new_held.n), "models": {}}
    for name in a.which:
        extra = extras[name].subset(np.arange(extras[name].n) < a.k)
        if extra.n < a.k:
            raise SystemExit(f"{name}: only {extra.n} complete samples, need {a.k}")
        t0 = time.perf_counter()
        tr = train.train(curves.combine(base, extra), opts)
        path = Path(a.models_dir) / f"{name}{a.k}.npz"
        modelfile.save(tr.model, path)
        res = {"model": str(path), "n_train": tr.model.meta["n_train"], "seconds": time.perf_counter() - t0,
               "test_zp_max_pp": tr.test["volume_zp_max_error_pp"],
               "validation_zp_max_pp": tr.validation["volume_zp_max_error_pp"],
               "test_force_nrmse": tr.test["force_nrmse"], "test_force_max": tr.test["force_max_error"],
               "new_held_out_zp_max_pp": train.evaluate(tr.model, new_held)["volume_zp_max_error_pp"]}
        out["models"][name] = res
        print(name, a.k, res, flush=True)
    write_json(out, a.out)


if __name__ == "__main__":
    main()
