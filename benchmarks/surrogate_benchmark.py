"""Surrogate side by side on one held-out split: neural ensemble vs GP on curve-POD
coefficients, learning curves over the training-set size, time per prediction, and the
speed-up against the FOM measured in the same run.

Run: python benchmarks/surrogate_benchmark.py datasets/reference/run/campaign.nc \
         [--sizes 25,50,100,full] [--fom-runs 1] [--hidden 256,256,256,256,256] [--warp-knots 8]
         [--out benchmarks/surrogate_benchmark.json]
Timings are medians of --repeats repeats, interleaved with those of any --compare models
(ratios measured in the same run). The summary, the timings and --model-out use the largest size trained ("full": every
training sample). With --model MODEL a saved model is scored and timed instead (no
training, no GP).
Every model is scored on the campaign's test split with the metrics of
oomech.surrogate.metrics (force NRMSE and max error relative to each curve's maximum,
ZP volume max error in percentage points).
"""
from __future__ import annotations

import argparse
import json
import logging
import sys
import time

import numpy as np

from oomech import provenance


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("campaign")
    ap.add_argument("--sizes", default="25,50,100,full")
    ap.add_argument("--members", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=6000)
    ap.add_argument("--hidden", default=None, help="hidden layer widths, e.g. 256,256,256,256,256 (default: TrainConfig's)")
    ap.add_argument("--warp-knots", dest="warp_knots", type=int, default=0,
                    help="learned time warp of the neural model's ZP curves, pieces per segment (0: none)")
    ap.add_argument("--fom-runs", type=int, default=1, help="FOM runs (4 protocols each) timed for the speed-up (0: none)")
    ap.add_argument("--model-out", default=None, help="also save the neural model of the largest size here")
    ap.add_argument("--model", default=None,
                    help="time and score this saved model instead of training (no learning curve, no GP)")
    ap.add_argument("--repeats", type=int, default=5,
                    help="timing repeats (200 single predictions and one 10^4 batch each); the medians are reported")
    ap.add_argument("--compare", default="",
                    help="saved models (comma-separated) timed in the same repeats, interleaved: "
                         "their medians and this model's time over theirs")
    ap.add_argument("--out", default="benchmarks/surrogate_benchmark.json")
    a = ap.parse_args(argv)
    if a.repeats < 1:
        ap.error(f"--repeats: allowed range is integers >= 1, got {a.repeats}")
    logging.basicConfig(level=logging.WARNING)
    given = [o for o, v in (("--hidden", a.hidden), ("--model-out", a.model_out)) if v is not None]
    given += [o for o, v, d in (("--sizes", a.sizes, "25,50,100,full"), ("--members", a.members, 5),
                                ("--epochs", a.epochs, 6000), ("--warp-knots", a.warp_knots, 0)) if v != d]
    if a.model and given:
        ap.error(f"--model times a saved model without training; {', '.join(given)} would be ignored")

    from oomech.datasets import store
    from oomech.progress import epoch_progress
    from oomech.surrogate import curves, metrics, modelfile, network, train
    from oomech.surrogate.model import prediction_threads

    cs = curves.from_campaign(store.open_campaign(a.campaign))
    hidden = {} if a.hidden is None else {"hidden": tuple(int(h) for h in a.hidden.split(","))}
    n_train = int(np.sum(cs.split == "train"))
    te = cs.where("test")
    sizes = sorted({n_train if s == "full" else min(int(s), n_train) for s in a.sizes.split(",")})
    if a.model:
        model, rows = modelfile.load(a.model), []
        test = train.evaluate(model, te)
        gp_pred = None
    else:
        rows, full = [], None
        for n in sizes:
            opts = train.TrainOptions(train_size=n, config=network.TrainConfig(members=a.members, max_epochs=a.epochs, **hidden),
                                      warp_knots=a.warp_knots).check()
            tr = train.train(cs, opts, progress=epoch_progress())
            sys.stderr.write("\n")
            gp_pred, gp_secs = train.gp_baseline(cs, opts)
            gp = metrics.summary(gp_pred(te.X), te.blocks)
            rows.append({"n_train": n, "neural": tr.test, "gp": gp, "neural_train_seconds": tr.result.seconds,
                         "gp_fit_seconds": gp_secs, "epochs": int(tr.result.train_loss.shape[0])})
            print(f"n={n}: neural force NRMSE {100 * tr.test['force_nrmse']:.3f} %, max {100 * tr.test['force_max_error']:.2f} %, "
                  f"V_ZP {tr.test['volume_zp_max_error_pp']:.3f} pp | GP {100 * gp['force_nrmse']:.3f} %, "
                  f"max {100 * gp['force_max_error']:.2f} %, V_ZP {gp['volume_zp_max_error_pp']:.3f} pp", flush=True)
            full = (tr, gp_pred)       # timed and summarised below: the largest size trained
        tr, gp_pred = full
        model = tr.model
        test = tr.test
    if a.model_out and not a.model:
        import dataclasses

        from oomech.pipeline import sha256_file
        modelfile.save(dataclasses.replace(model, meta=model.meta | {"campaign_sha": sha256_file(a.campaign)}), a.model_out)
    x1 = te.X[:1]
    rng = np.random.default_rng(0)
    X4 = model.box.from_unit(rng.uniform(-1, 1, (10_000, len(model.box.names))))
    others = [(path, modelfile.load(path)) for path in filter(None, a.compare.split(","))]
    timed = [("", model)] + others
    for _, m in timed:
        m.predict(x1, spread=False)
        m.predict(X4[:100], spread=False, check=False)
    # repeats interleaved between the models, so that a slow spell of the machine hits all
    reps = 200
    times = {path: ([], [], []) for path, _ in timed}
    for _ in range(a.repeats):
        for path, m in timed:
            t0 = time.perf_counter()
            for _ in range(reps):
                m.predict(x1, spread=True, check=False)
            times[path][0].append((time.perf_counter() - t0) / reps)
            t0 = time.perf_counter()
            m.predict(X4, spread=False, check=False)
            times[path][1].append(time.perf_counter() - t0)
            t0 = time.perf_counter()            # the same batch in one thread
            m.predict(X4, spread=False, check=False, workers=1)
            times[path][2].append(time.perf_counter() - t0)
    one, batch, batch1 = (float(np.median(v)) for v in times[""])
    compared = {path: {"seconds_one_prediction_4_protocols_with_spread": float(np.median(o)),
                       "seconds_10000_predictions": float(np.median(b)),
                       "seconds_10000_predictions_one_thread": float(np.median(b1)),
                       "seconds_one_repeats": o, "seconds_10000_repeats": b, "seconds_10000_one_thread_repeats": b1,
                       "ratio_one": one / float(np.median(o)), "ratio_10000": batch / float(np.median(b))}
                for path, (o, b, b1) in times.items() if path}
    gp_one = None
    if gp_pred is not None:
        t0 = time.perf_counter()
        for _ in range(20):
            gp_pred(x1)
        gp_one = (time.perf_counter() - t0) / 20
    # FOM on the same four protocols at a test sample, in this run, with the campaign's
    # solver table (the FOM the surrogate replaces in calibration and verification)
    solver = {str(k): v for k, v in cs.spec.get("solver", [])}
    from oomech.datasets.spec import ProtocolSpec
    from oomech.fom import mesh as mesh_mod
    from oomech.fom.parameters import Parameters
    from oomech.fom.simulate import simulate
    fom_secs = []
    for i in range(a.fom_runs):
        vals = dict(zip(model.box.names, te.X[i]))
        geo = mesh_mod.Geometry(vals.pop("D"), vals.pop("t_zp"))
        t0 = time.perf_counter()
        for tag, p in model.protocols.items():
            prot = ProtocolSpec(p["kind"], tuple((k, v) for k, v in p["options"])).build(geo.D)
            simulate(p["case"], prot, Parameters(vals), mesh=cs.spec["mesh"], geometry=geo, solver=solver)
        fom_secs.append(time.perf_counter() - t0)
    fom = float(np.mean(fom_secs)) if fom_secs else None
    res = {"campaign": a.campaign, "dataset_hash": cs.spec_hash, "usable_samples": int(cs.n),
           "dropped_samples": int(cs.dropped), "test_samples": int(te.n), "learning_curve": rows,
           "model": a.model or "", "test": test if a.model else None, "compared": compared,
           "surrogate": {"force_nrmse": test["force_nrmse"], "force_max_error": test["force_max_error"],
                         "volume_zp_max_error_pp": test["volume_zp_max_error_pp"],
                         "gp_force_nrmse": rows[-1]["gp"]["force_nrmse"] if rows else None,
                         "gp_volume_zp_max_error_pp": rows[-1]["gp"]["volume_zp_max_error_pp"] if rows else None,
                         "seconds_one_prediction_4_protocols_with_spread": one,
                         "seconds_10000_predictions": batch, "seconds_10000_predictions_one_thread": batch1,
                         "prediction_threads": prediction_threads(len(X4)),
                         "gp_seconds_one_prediction": gp_one,
                         "timing_repeats": a.repeats, "seconds_one_repeats": times[""][0],
                         "seconds_10000_repeats": times[""][1], "seconds_10000_one_thread_repeats": times[""][2],
                         "fom_seconds_4_protocols": fom, "fom_solver": solver, "speedup": fom / one if fom else None,
                         "n_train": int(model.meta["n_train"]),
                         "modes": model.meta["modes"], "members": model.ensemble.members,
                         "hidden": [int(W.shape[2]) for W, _ in model.ensemble.layers[:-1]]}}
    provenance.write(json.loads(json.dumps(res)), a.out)
    print(json.dumps(res["surrogate"], indent=1))


if __name__ == "__main__":
    main()
