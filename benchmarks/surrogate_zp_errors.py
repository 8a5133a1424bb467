"""Where the surrogate's ZP volume error sits: at the sharp features of each curve.

For every held-out sample and protocol, the point of the largest ZP volume error |V_pred -
V_FOM| (pp) is compared with the curve's own sharpness there: the largest second
difference |V[j-1] - 2 V[j] + V[j+1]| within two points of the error's maximum, relative
to the sample's median second difference, and the share of the curve's points at least
that sharp. A smooth regression (POD of the curves + MLP) cannot follow kinks whose time
moves with the parameters (bursts of fibre relaxation and, smaller, seal events of the
drained surface: benchmarks/zp_kinks.py); if the largest errors sit at the rarest,
sharpest points, more samples shrink them slowly and a better fit of the smooth part does
not reach them. Also reported: the same on the training split (what the model was fitted
to), the median error over samples at the worst points, and the ensemble's error /
spread there (does the reported spread warn of them?).

Run: python benchmarks/surrogate_zp_errors.py [--campaign datasets/reference/gridded/run/campaign.nc]
         [--model datasets/reference/gridded/surrogate.npz] [--out benchmarks/surrogate_zp_errors.json]
"""
from __future__ import annotations

import argparse

import numpy as np

from oomech import provenance


def sharpness(Y):
    """(n, points) |second difference| in pp, zero at the ends."""
    return np.pad(100.0 * np.abs(np.diff(Y, 2, axis=1)), ((0, 0), (1, 1)))


def where_errors_sit(pred, ref, breakpoints, top=6, std=None):
    """``std``: the ensemble's reported spread of ``pred``: also the error / spread at each
    worst point and how high the spread there ranks within its curve."""
    E = 100.0 * np.abs(pred - ref)
    d2 = sharpness(ref)
    j = E.argmax(axis=1)
    loc = np.array([d2[i, max(jj - 2, 0):jj + 3].max() for i, jj in enumerate(j)])
    med = np.maximum(np.median(d2, axis=1), 1e-12)
    share = np.array([np.mean(d2[i] >= loc[i]) for i in range(len(j))])
    bp = np.asarray(breakpoints)
    dist_bp = np.array([int(np.min(np.abs(bp - jj))) for jj in j])
    order = np.argsort(E.max(axis=1))[::-1][:top]
    extra = {}
    if std is not None:
        S = 100.0 * np.asarray(std)
        extra = {"error_over_spread_at_max": [float(E[i, j[i]] / S[i, j[i]]) for i in order],
                 "spread_quantile_at_max": [float(np.mean(S[i] <= S[i, j[i]])) for i in order]}
    return extra | {"max_error_pp": [float(E[i].max()) for i in order],
            "point_of_max": [int(j[i]) for i in order],
            "points_from_breakpoint": [int(dist_bp[i]) for i in order],
            "local_sharpness_over_median": [float(loc[i] / med[i]) for i in order],
            "share_of_points_as_sharp": [float(share[i]) for i in order],
            "median_over_samples_error_pp_at_those_points": [float(np.median(E[:, j[i]])) for i in order],
            "all_samples": {"max_error_pp_mean": float(E.max(axis=1).mean()),
                            "share_of_points_as_sharp_median": float(np.median(share))}}


def main(argv=None):
    from oomech.datasets import store
    from oomech.surrogate import curves, modelfile

    ap = argparse.ArgumentParser()
    ap.add_argument("--campaign", default="datasets/reference/gridded/run/campaign.nc")
    ap.add_argument("--model", default="datasets/reference/gridded/surrogate.npz")
    ap.add_argument("--out", default="benchmarks/surrogate_zp_errors.json")
    a = ap.parse_args(argv)
    cs = curves.from_campaign(store.open_campaign(a.campaign))
    m = modelfile.load(a.model)
    out = {"campaign": a.campaign, "model": a.model, "dataset_hash": m.meta.get("dataset_hash"), "splits": {}}
    for split in ("test", "train"):
        s = cs.where(split)
        p = m.predict(s.X, spread=True, check=False, precision="float64")
        out["splits"][split] = {"n": int(s.n), "protocols": {
            k[0]: where_errors_sit(p[k], s.blocks[k], cs.breakpoints[k[0]], std=p[k + ("std",)])
            for k in s.blocks if k[1] == "volume_zp"}}
    provenance.write(out, a.out)
    for split, v in out["splits"].items():
        for tag, r in v["protocols"].items():
            print(f"{split} {tag}: max {np.round(r['max_error_pp'][:3], 3)} pp at points as sharp as the sharpest "
                  f"{np.round(100 * np.array(r['share_of_points_as_sharp'][:3]), 1)} % of the curve")


if __name__ == "__main__":
    main()
