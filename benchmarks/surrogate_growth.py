"""How the surrogate's ZP volume error falls as the gridded campaign grows, measured on
one fixed set of held-out samples.

The gridded campaign's 308 training samples plus the first K new training samples of the
grown Sobol design (datasets/reference/gridded_1024, partial while it runs), with the
committed model's settings (5 members of 5 x 256, 6000 epochs, seed 0). K = 0 is the
committed model itself (datasets/reference/gridded/surrogate.npz, trained with those
settings on the 308), so it is scored, not retrained. Every model is scored on the same
samples: the gridded campaign's 76 validation and test samples (fixed, whatever K), and
the grown design's new held-out samples complete at the time of the run. Per sample the
largest ZP error over the four protocols (pp, ensemble mean); reported: how many are above
the goal, their median, 90 % quantile and maximum, and a power law n^-a fitted to the
median and to the maximum over the training sizes of the rows that add grown samples only
(with --warp-knots, K = 0 is still the unwarped committed model, scored as the baseline and
left out of the fit).
With --extra, one more row trains on the largest K plus every training sample of the listed
campaigns (enrichment campaigns of the same FOM question, e.g. datasets/reference/gridded_error),
scored on the same held-out samples.

Run: python benchmarks/surrogate_growth.py [--k 0,all] [--extra A.nc,B.nc] [--epochs 6000]
         [--goal 0.3] [--models-dir out/growth] [--out benchmarks/surrogate_growth.json]
("all": every new training sample complete now.)
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from oomech import provenance

BASE = "datasets/reference/gridded/run/campaign.nc"
BASE_MODEL = "datasets/reference/gridded/surrogate.npz"
GROWN = "datasets/reference/gridded_1024/run/campaign.nc"
BASE_SAMPLES = 384


sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))     # surrogate_error_map beside it


def scores(model, cs, goal) -> dict:
    from surrogate_error_map import zp_maxima

    e, _, _ = zp_maxima(model, cs)
    return {"samples": int(e.size), "above_goal": int(np.sum(e > goal)), "median_pp": float(np.median(e)),
            "q90_pp": float(np.quantile(e, 0.9)), "max_pp": float(e.max())}


def power_law(n, y) -> float | None:
    """Exponent a of y ~ n^-a, least squares in log-log (None below two sizes)."""
    n, y = np.asarray(n, float), np.asarray(y, float)
    if np.unique(n).size < 2:
        return None
    return float(-np.polyfit(np.log(n), np.log(y), 1)[0])


def main(argv=None):
    from oomech.datasets import store
    from oomech.surrogate import curves, modelfile, network, train

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--k", default="0,all", help="new training samples added, comma-separated ('all': every one done)")
    ap.add_argument("--extra", default="", help="comma-separated campaigns whose training samples one more row adds")
    ap.add_argument("--epochs", type=int, default=6000)
    ap.add_argument("--warp-knots", dest="warp_knots", type=int, default=0,
                    help="learned time warp of the ZP curves in the trained rows (pieces per segment; 0: none)")
    ap.add_argument("--goal", type=float, default=0.3, help="ZP volume max error goal, pp")
    ap.add_argument("--models-dir", dest="models_dir", default="out/growth")
    ap.add_argument("--out", default="benchmarks/surrogate_growth.json")
    a = ap.parse_args(argv)
    base = curves.from_campaign(store.open_campaign(BASE))
    grown = curves.from_campaign(store.open_campaign(GROWN))
    new = grown.sample >= BASE_SAMPLES
    new_train = grown.subset(new & (grown.split == "train"))
    new_held = grown.subset(new & (grown.split != "train"))
    held = base.subset(base.split != "train")
    ks = sorted({new_train.n if k == "all" else int(k) for k in a.k.split(",")})
    if ks[-1] > new_train.n:
        raise SystemExit(f"--k {ks[-1]}: only {new_train.n} new training samples are complete")
    extra_paths = [p for p in a.extra.split(",") if p]
    extra = [c.subset(c.split == "train") for c in (curves.from_campaign(store.open_campaign(p)) for p in extra_paths)]
    opts = train.TrainOptions(config=network.TrainConfig(members=5, hidden=(256,) * 5, max_epochs=a.epochs, seed=0),
                              warp_knots=a.warp_knots).check()
    out = {"goal_pp": a.goal, "base_campaign": BASE, "grown_campaign": GROWN,
           "grown_samples_complete": int(grown.n), "new_training_samples_complete": int(new_train.n),
           "fixed_held_out": int(held.n), "new_held_out": int(new_held.n), "epochs": a.epochs, "warp_knots": a.warp_knots, "rows": [],
           "extra_campaigns": [{"path": p, "training_samples": int(c.n)} for p, c in zip(extra_paths, extra)]}
    runs = [(k, ()) for k in ks] + ([(ks[-1], tuple(extra))] if extra else [])
    for k, more in runs:
        t0 = time.perf_counter()
        if k == 0 and not more:
            model, path = modelfile.load(BASE_MODEL), BASE_MODEL
            cfg = model.meta["config"]
            if (model.meta["n_train"], tuple(cfg["hidden"]), cfg["members"], cfg["max_epochs"]) != \
                    (int(np.sum(base.split == "train")), opts.config.hidden, 5, a.epochs):
                raise SystemExit(f"{BASE_MODEL} was not trained with this run's settings; leave 0 out of --k")
        else:
            tr = train.train(curves.combine(base, new_train.subset(np.arange(new_train.n) < k), *more), opts)
            model, path = tr.model, str(Path(a.models_dir) / (f"grown{k}" + ("+extra" if more else "")
                                                              + (f"-warp{a.warp_knots}" if a.warp_knots else "") + ".npz"))
            modelfile.save(model, path)
        row = {"k": k, "extra_samples": int(sum(c.n for c in more)), "n_train": int(model.meta["n_train"]), "model": path, "seconds": time.perf_counter() - t0,
               "fixed_held_out": scores(model, held, a.goal),
               "test_split": scores(model, base.subset(base.split == "test"), a.goal),
               "validation_split": scores(model, base.subset(base.split == "validation"), a.goal),
               "test_force_nrmse": train.evaluate(model, base.subset(base.split == "test"))["force_nrmse"]}
        if new_held.n:
            row["new_held_out"] = scores(model, new_held, a.goal)
        out["rows"].append(row)
        f = row["fixed_held_out"]
        print(f"K={k}{' + extra' if more else ''} (n_train {row['n_train']}): fixed held-out {f['above_goal']} of {f['samples']} above "
              f"{a.goal} pp, median {f['median_pp']:.3f}, q90 {f['q90_pp']:.3f}, max {f['max_pp']:.3f} pp; "
              f"test max {row['test_split']['max_pp']:.3f} pp", flush=True)
    # sizes of one design only: no extra campaigns, and with warps not the unwarped committed K = 0
    grown_rows = [r for r in out["rows"] if not r["extra_samples"] and not (a.warp_knots and r["k"] == 0)]
    n = [r["n_train"] for r in grown_rows]
    out["power_law_exponent"] = {q: power_law(n, [r["fixed_held_out"][f"{q}_pp"] for r in grown_rows])
                                 for q in ("median", "q90", "max")}
    provenance.write(out, a.out)


if __name__ == "__main__":
    main()
