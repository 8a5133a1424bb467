"""The history surrogate side by side (issue 49, item 4): held-out random histories, the
paper's four protocols against the fixed-protocol surrogate, a learning curve.

Run: python benchmarks/history_benchmark.py HISTORIES.nc [--sizes 100,200,full]
         [--members 3] [--epochs 400] [--hidden 64]
         [--paper CAMPAIGN.nc --surrogate MODEL.npz] [--model-out H.npz]
         [--out benchmarks/history_benchmark.json]

HISTORIES.nc: a history campaign (e.g. datasets/reference/histories/spec.toml's). For each
training size (the first n training histories; "full": all) a model is trained (stopped on
the validation split) and scored on the test split: force NRMSE per history (median, max),
force max error (% of the curve's peak), ZP volume max error (pp). With --paper (a
fixed-protocol campaign over the same inputs, e.g. the converged reference campaign) and
--surrogate (a model trained on it), the largest model predicts the paper's protocols of
that campaign's test split at each sample's inputs (on its own points for the protocol,
interpolated to the campaign's) beside the fixed-protocol surrogate, both against the
campaign's FOM curves; a sample whose protocol or geometry the history model does not
cover is left out and listed. Time per prediction: benchmarks/history_timing.py.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from oomech import provenance


def paper_protocols(model, paper_path, surrogate_path) -> dict:
    """Errors of the history model and the fixed-protocol surrogate on the paper's
    protocols of ``paper_path``'s test split (FOM curves the reference)."""
    from oomech.datasets import store
    from oomech.datasets.spec import ProtocolSpec
    from oomech.surrogate import history as H
    from oomech.surrogate import metrics, modelfile

    ds = store.open_campaign(paper_path)
    fixed = modelfile.load(surrogate_path)
    test = np.nonzero(ds.split.values == "test")[0]
    names = list(model.names)
    X = np.stack([ds[f"param_{n}"].values[test].astype(float) for n in names], axis=1)
    Xf = np.stack([ds[f"param_{n}"].values[test].astype(float) for n in fixed.box.names], axis=1)
    pred_fixed = fixed.predict(Xf, spread=False, check=False)
    out, outside = {}, []
    for tag, info in fixed.protocols.items():
        case = info["case"]
        ps = ProtocolSpec(info["kind"], tuple((k, v) for k, v in info["options"]))
        if case not in model.cases:
            continue
        rows = {"history": {"force_nrmse": [], "force_max": [], "vzp_pp": []},
                "fixed": {"force_nrmse": [], "force_max": [], "vzp_pp": []}}
        for k, i in enumerate(test):
            if str(ds[f"status_{tag}"].values[i]) != "ok":
                continue
            D = float(ds.param_D.values[i])
            prot = ps.build(D)
            geo = {g: float(ds[f"param_{g}"].values[i]) for g in ("D", "t_zp") if f"param_{g}" in ds}
            why = model.refusal(case, prot, geo)
            if why:
                outside.append(f"{tag} sample {int(i)}: {why}")
                continue
            t = fixed.times(tag, D)
            ts = model.grid_times(prot)
            seq = H.Sequences(model.cases, np.array([model.cases.index(case)]), model.box.to_unit(X[k:k + 1]),
                              (ts,), (prot(ts),), (np.zeros((ts.size, 3)),))
            (p,) = model.predict(seq)
            F, V = ds[f"force_{tag}"].values[i].astype(float), ds[f"volume_zp_{tag}"].values[i].astype(float)
            for who, f, v in (("history", np.interp(t, ts, p[:, 0]), np.interp(t, ts, p[:, 1])),
                              ("fixed", pred_fixed[(tag, "force")][k], pred_fixed[(tag, "volume_zp")][k])):
                rows[who]["force_nrmse"].append(float(metrics.force_nrmse(f, F)[0]))
                rows[who]["force_max"].append(float(metrics.curve_errors(f, F, "force")[0]))
                rows[who]["vzp_pp"].append(float(metrics.curve_errors(v, V, "volume_zp")[0]))
        out[tag] = {who: {"samples": len(r["force_nrmse"]),
                          "force_nrmse_median": float(np.median(r["force_nrmse"])),
                          "force_nrmse_max": float(np.max(r["force_nrmse"])),
                          "force_max_error": float(np.max(r["force_max"])),
                          "volume_zp_max_error_pp": float(np.max(r["vzp_pp"]))}
                    for who, r in rows.items() if r["force_nrmse"]}
        if len(out[tag]) == 2:
            out[tag]["force_nrmse_median_ratio"] = (out[tag]["history"]["force_nrmse_median"]
                                                    / out[tag]["fixed"]["force_nrmse_median"])
    out["outside_the_history_class"] = outside
    return out


def main(argv=None):
    from oomech.datasets import store
    from oomech.surrogate import history as H

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("campaign")
    ap.add_argument("--sizes", default="full", help="training sizes, comma-separated ('full': every training history)")
    ap.add_argument("--members", type=int, default=H.HistoryConfig.members)
    ap.add_argument("--epochs", type=int, default=H.HistoryConfig.max_epochs)
    ap.add_argument("--hidden", type=int, default=H.HistoryConfig.hidden)
    ap.add_argument("--paper", default=None, help="a fixed-protocol campaign over the same inputs (test split scored)")
    ap.add_argument("--surrogate", default=None, help="the fixed-protocol surrogate trained on --paper")
    ap.add_argument("--model-out", default=None, help="save the largest model here")
    ap.add_argument("--out", default="benchmarks/history_benchmark.json")
    a = ap.parse_args(argv)
    ds = store.open_campaign(a.campaign)
    seqs, box, split = H.from_campaign(ds)
    spec = json.loads(ds.attrs["spec"])
    (prot,) = spec["protocols"]
    hc = {k: v for k, v in prot["options"] if k != "seed"}
    grid = {"rate": spec["output_rate"], "min_points": spec["min_points"], "hold_points": spec["hold_points"],
            "hold_first": spec["hold_first"]}
    train_idx = np.nonzero(split == "train")[0]
    val, test = (seqs.subset(np.nonzero(split == k)[0]) for k in ("validation", "test"))
    cfg = H.HistoryConfig(members=a.members, max_epochs=a.epochs, hidden=a.hidden)
    curve, model = [], None
    for s in a.sizes.split(","):
        n = train_idx.size if s == "full" else min(int(s), train_idx.size)
        t0 = time.perf_counter()
        model, best = H.train(seqs.subset(train_idx[:n]), val, box, cfg, history_class=hc, grid=grid,
                              meta={"n_train": int(n), "dataset_hash": str(ds.attrs.get("spec_hash", ""))})
        row = {"n_train": int(n), "train_seconds": time.perf_counter() - t0, "test": H.metrics(model, test),
               "validation": H.metrics(model, val)}
        curve.append(row)
        print(json.dumps(row), flush=True)
    result = {"question": "history surrogate: held-out histories, learning curve, the paper's protocols",
              "campaign": a.campaign, "config": {"members": a.members, "epochs": a.epochs, "hidden": a.hidden},
              "learning_curve": curve}
    if a.paper and a.surrogate:
        result["paper_protocols"] = paper_protocols(model, a.paper, a.surrogate)
    if a.model_out:
        model.save(a.model_out)
    provenance.write(result, a.out, argv)


if __name__ == "__main__":
    main()
