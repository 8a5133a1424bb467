"""The three fast models side by side on one held-out split: the neural surrogate, the
GP on curve-POD coefficients and the POD-regression ROM, trained on the same first N
training samples of a campaign with field snapshots and scored on its test split at the
same points (the snapshot points, where the POD regression has its outputs), with the
metrics of oomech.surrogate.metrics; learning curves over N and time per prediction.

Run: python benchmarks/surrogate_vs_rom.py datasets/reference/substepped/fields \
         datasets/reference/substepped/fields_cyclic datasets/reference/substepped/fields_indentation \
         [--sizes 10,16,full] [--out benchmarks/surrogate_vs_rom.json]
The fields are not committed: `oomech dataset generate DIR.toml --out DIR --workers 2`
makes them (it reruns only the samples whose snapshots are missing).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
import time

import numpy as np

from oomech import provenance


def _first_train(snap, n):
    """A copy of ``snap`` whose training split is its first n training samples (the rest
    unused), matching surrogate.train.training_split's train_size."""
    split = snap.split.copy()
    idx = np.flatnonzero(split == "train")
    split[idx[n:]] = "unused"
    return dataclasses.replace(snap, split=split)


def _timed(f, reps=50):
    f()
    t0 = time.perf_counter()
    for _ in range(reps):
        f()
    return (time.perf_counter() - t0) / reps


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("campaigns", nargs="+", help="campaign directories with field snapshots")
    ap.add_argument("--sizes", default="10,16,full")
    ap.add_argument("--members", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=6000)
    ap.add_argument("--out", default="benchmarks/surrogate_vs_rom.json")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)

    from oomech.datasets import store
    from oomech.progress import epoch_progress
    from oomech.rom import regression
    from oomech.surrogate import curves, metrics, network, train

    out = {"sizes": a.sizes, "campaigns": []}
    for d in a.campaigns:
        cs = curves.from_campaign(store.open_campaign(f"{d}/campaign.nc"))
        n_train = int(np.sum(cs.split == "train"))
        sizes = sorted({n_train if s == "full" else min(int(s), n_train) for s in a.sizes.split(",")})
        snaps = {tag: regression.load_snapshots(d, *cs.protocols[tag]) for tag in cs.protocols}
        te = cs.where("test")
        rows = []
        for n in sizes:
            opts = train.TrainOptions(train_size=n, config=network.TrainConfig(members=a.members, max_epochs=a.epochs))
            t0 = time.perf_counter()
            nn = train.train(cs, opts, progress=epoch_progress()).model
            sys.stderr.write("\n")
            nn_secs = time.perf_counter() - t0
            gp, gp_secs = train.gp_baseline(cs, opts)
            nn_pred = nn.predict(te.X, spread=False, check=False, precision="float64")
            gp_pred = gp(te.X)
            row = {"n_train": n, "neural_train_seconds": nn_secs, "gp_fit_seconds": gp_secs, "protocols": {}}
            for tag, snap in snaps.items():
                st = snap.where("test")
                if not np.allclose(st.X, te.X):
                    raise SystemExit(f"{d}: the test samples of the curves and of the fields of {tag} differ")
                pts = snap.points
                ref = {(tag, q): st.outputs[q] for q in regression.OUTPUTS}
                t0 = time.perf_counter()
                rom = regression.build(_first_train(snap, n))
                rom_secs = time.perf_counter() - t0
                rp = rom.predict(st.X, fields=False)
                scores = {
                    "neural": metrics.summary({(tag, q): nn_pred[(tag, q)][:, pts] for q in regression.OUTPUTS}, ref),
                    "gp": metrics.summary({(tag, q): gp_pred[(tag, q)][:, pts] for q in regression.OUTPUTS}, ref),
                    "pod_regression": metrics.summary({(tag, q): rp[q] for q in regression.OUTPUTS}, ref)}
                row["protocols"][tag] = {k: {m: v[m] for m in ("force_nrmse", "force_max_error",
                                                                 "volume_zp_max_error_pp")} for k, v in scores.items()}
                row["protocols"][tag]["pod_regression_build_seconds"] = rom_secs
                row["protocols"][tag]["pod_regression_modes"] = rom.meta["modes"]
                if n == n_train:
                    x1 = st.X[:1]
                    row["protocols"][tag]["seconds_one_prediction"] = {
                        "neural_all_protocols_with_spread": _timed(lambda: nn.predict(x1, check=False), 200),
                        "gp_all_protocols": _timed(lambda: gp(x1), 20),
                        "pod_regression_outputs": _timed(lambda: rom.predict(x1, fields=False)),
                        "pod_regression_outputs_and_fields": _timed(lambda: rom.predict(x1, fields=True))}
                s = row["protocols"][tag]
                print(f"{d} {tag} n={n}: " + " | ".join(
                    f"{k} {100 * s[k]['force_nrmse']:.2f} % / {100 * s[k]['force_max_error']:.1f} % / "
                    f"{s[k]['volume_zp_max_error_pp']:.2f} pp" for k in ("neural", "gp", "pod_regression")), flush=True)
            rows.append(row)
        out["campaigns"].append({"campaign": d, "dataset_hash": cs.spec_hash, "usable_samples": int(cs.n),
                                 "test_samples": int(te.n), "snapshot_points": {t: int(s.points.size) for t, s in snaps.items()},
                                 "learning_curve": rows})
        provenance.write(json.loads(json.dumps(out)), a.out)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
