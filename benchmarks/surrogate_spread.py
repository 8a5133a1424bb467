"""Is the surrogate's ensemble spread a usable error estimate? Scores a saved model's
spread against its campaign's curves on every split (oomech.surrogate.metrics.spread_calibration).

Run: python benchmarks/surrogate_spread.py [datasets/reference/surrogate.npz]
         [--campaign datasets/reference/run/campaign.nc] [--out benchmarks/surrogate_spread.json]
         [--scaled-out MODEL]
"splits" scores the model's spread as it reports it (times its spread_scale), "unscaled"
the ensemble's own.
"""
from __future__ import annotations

import argparse
import dataclasses
import logging

from oomech import provenance


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", nargs="?", default="datasets/reference/surrogate.npz")
    ap.add_argument("--campaign", default="datasets/reference/run/campaign.nc")
    ap.add_argument("--out", default="benchmarks/surrogate_spread.json")
    ap.add_argument("--scaled-out", dest="scaled_out", default=None,
                    help="also save the model with its spread scaled to the validation errors "
                         "(surrogate.train.scale_spread; what training does since the factor exists)")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)

    from oomech.datasets import store
    from oomech.errors import InputError
    from oomech.surrogate import curves, metrics, modelfile, train

    model = modelfile.load(a.model)
    cs = curves.from_campaign(store.open_campaign(a.campaign))
    if model.meta.get("dataset_hash") != cs.spec_hash:
        raise InputError("campaign", f"the model learned campaign {model.meta.get('dataset_hash')}, "
                                     f"{a.campaign} is {cs.spec_hash}")
    out = {"model": a.model, "campaign": a.campaign,
           "members": int(model.ensemble.members), "spread_scale": dict(model.spread_scale), "splits": {},
           "unscaled": {}}
    for split in ("train", "validation", "test"):
        s = cs.where(split)
        if s.n:
            pred = model.predict(s.X, spread=True, check=False, precision="float64")
            out["splits"][split] = {"samples": int(s.n)} | metrics.spread_calibration(pred, s.blocks)
            raw = model.with_spread_scale({}).predict(s.X, spread=True, check=False, precision="float64")
            out["unscaled"][split] = metrics.spread_calibration(raw, s.blocks)
    if a.scaled_out:
        scaled, _ = train.scale_spread(model, cs.where("validation"))
        modelfile.save(dataclasses.replace(scaled, meta=scaled.meta | {"spread_scale": scaled.spread_scale}),
                       a.scaled_out)
        out["scaled_model"] = {"path": a.scaled_out, "spread_scale": dict(scaled.spread_scale)}
    provenance.write(out, a.out)
    for split, v in out["splits"].items():
        logging.getLogger("spread").warning("%s (%d): %s", split, v["samples"], {
            q: round(v[q]["rms_z"], 2) for q in v if q != "samples"})
    return out


if __name__ == "__main__":
    main()
