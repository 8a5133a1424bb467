"""Per split and per protocol: where saved surrogates stand against the ZP volume goal.

For every model, on the validation, test and training samples of its campaign: the ZP
volume max error of each sample (pp, the ensemble mean against the FOM curve), per
protocol its maximum and median over the samples, over all protocols the maximum, the
median and the count above the goal; force NRMSE and max error (relative to each curve's
maximum, oomech.surrogate.metrics). Models are scored on the same samples, so their
numbers compare directly.

With --average, the mean of the models' predictions is scored too (a larger ensemble of
mixed designs: do their errors cancel?).

Run: python benchmarks/surrogate_splits.py MODEL.npz [MODEL.npz ...] [--average]
         [--campaign datasets/reference/gridded/run/campaign.nc] [--goal 0.3]
         [--out benchmarks/surrogate_splits.json]
"""
from __future__ import annotations

import argparse

import numpy as np

from oomech import provenance


def predictions(model, cs) -> dict:
    return model.predict(cs.X, spread=False, check=False, precision="float64")


def score(P: dict, protocols, cs, goal: float) -> dict:
    """The numbers above for predicted blocks ``P`` (the ensemble means of every sample)."""
    from oomech.surrogate import metrics

    out = {}
    for split in ("validation", "test", "train"):
        mask = cs.split == split
        if not mask.any():
            continue
        worst = np.zeros(int(mask.sum()))
        per = {}
        for tag in protocols:
            k = (tag, "volume_zp")
            e = metrics.curve_errors(P[k][mask], cs.blocks[k][mask], "volume_zp")
            worst = np.maximum(worst, e)
            per[tag] = {"max_pp": float(e.max()), "median_pp": float(np.median(e)), "above_goal": int(np.sum(e > goal))}
        s = metrics.summary({k: P[k][mask] for k in cs.blocks}, {k: cs.blocks[k][mask] for k in cs.blocks})
        out[split] = {"samples": int(mask.sum()), "volume_zp_max_pp": float(worst.max()),
                      "volume_zp_median_pp": float(np.median(worst)), "above_goal": int(np.sum(worst > goal)),
                      "force_nrmse": float(s["force_nrmse"]), "force_max_error": float(s["force_max_error"]),
                      "per_protocol": per}
    return out


def main(argv=None):
    from oomech.datasets import store
    from oomech.surrogate import curves, modelfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="+")
    ap.add_argument("--campaign", default="datasets/reference/gridded/run/campaign.nc")
    ap.add_argument("--goal", type=float, default=0.3, help="ZP volume max error goal, pp")
    ap.add_argument("--average", action="store_true",
                    help="also score the mean of the models' predictions (one larger, mixed ensemble)")
    ap.add_argument("--out", default="benchmarks/surrogate_splits.json")
    a = ap.parse_args(argv)
    cs = curves.from_campaign(store.open_campaign(a.campaign))
    res = {"campaign": a.campaign, "dataset_hash": cs.spec_hash, "goal_pp": a.goal, "models": {}}
    def report(name, r):
        held = sum(r[s]["above_goal"] for s in ("validation", "test") if s in r)
        print(f"{name}: held-out above {a.goal} pp: {held}; " + "; ".join(
            f"{s} max {v['volume_zp_max_pp']:.3f} median {v['volume_zp_median_pp']:.3f} force {100 * v['force_nrmse']:.3f} %"
            for s, v in r.items()), flush=True)

    preds, protocols = [], None
    for path in a.models:
        m = modelfile.load(path)
        if m.meta.get("dataset_hash") != cs.spec_hash:
            raise SystemExit(f"{path}: trained on dataset {m.meta.get('dataset_hash')}, not this campaign's {cs.spec_hash}")
        if protocols is not None and tuple(m.protocols) != protocols:
            raise SystemExit(f"{path}: other protocols than {a.models[0]}")
        protocols = tuple(m.protocols)
        P = predictions(m, cs)
        if a.average:
            preds.append(P)
        r = score(P, protocols, cs, a.goal)
        res["models"][path] = {"warped_blocks": ["/".join(m.blocks[b]) for b, _ in m.warp_layout],
                               "epochs": m.meta.get("epochs"), "start": m.meta.get("start"), **r}
        report(path, r)
    if a.average:
        mean = {k: np.mean([P[k] for P in preds], axis=0) for k in preds[0]}
        r = score(mean, protocols, cs, a.goal)
        res["average"] = {"models": list(a.models), **r}
        report(f"mean of the {len(preds)} models", r)
    provenance.write(res, a.out)


if __name__ == "__main__":
    main()
