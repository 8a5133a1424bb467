"""How learnable are the curves of different campaigns of the same design? The same
surrogate training on the same samples (the first N that are complete in every campaign
given), the same split, scored on that split's test samples of each campaign.

Campaigns of one design differ only in how the FOM integrated time (default adaptive
control, the accurate adaptive control, a fixed step grid): what differs in the scores is
how well a surrogate can learn each one's map from parameters to curves.

    python benchmarks/campaign_learnability.py datasets/reference/run/campaign.nc \\
        datasets/reference/substepped/run/campaign.nc datasets/reference/gridded/run/campaign.nc \\
        --out benchmarks/campaign_learnability.json
"""
from __future__ import annotations

import argparse
import logging

import numpy as np

from oomech import provenance


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("campaigns", nargs="+")
    ap.add_argument("--samples", type=int, default=None, help="use samples below this index (default: all common)")
    ap.add_argument("--members", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=6000)
    ap.add_argument("--out", default="benchmarks/campaign_learnability.json")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)

    from oomech.datasets import store
    from oomech.errors import InputError
    from oomech.surrogate import curves, network, train

    sets = [curves.from_campaign(store.open_campaign(p)) for p in a.campaigns]
    common = set(sets[0].sample.tolist())
    for cs in sets[1:]:
        common &= set(cs.sample.tolist())
    if a.samples is not None:
        common = {s for s in common if s < a.samples}
    common = np.array(sorted(common))
    if common.size < 8:
        raise InputError("campaigns", f"only {common.size} samples are complete in every campaign; need 8")
    out = {"samples": common.tolist(), "campaigns": {}}
    split0 = None
    for path, cs in zip(a.campaigns, sets):
        sub = cs.subset(np.isin(cs.sample, common))
        order = np.argsort(sub.sample)
        split = sub.split[order]
        if split0 is None:
            split0 = split
        elif not np.array_equal(split, split0):
            raise InputError("campaigns", f"{path} splits the common samples differently")
        opts = train.TrainOptions(config=network.TrainConfig(members=a.members, max_epochs=a.epochs))
        tr = train.train(sub, opts)
        t = tr.test
        out["campaigns"][path] = {"spec_hash": cs.spec_hash, "n_train": int(np.sum(split == "train")),
                                  "n_test": int(np.sum(split == "test")), "test": t,
                                  "epochs": int(tr.result.train_loss.shape[0]),
                                  "best_val_loss": float(np.min(tr.result.val_loss)),
                                  "train_loss_min": float(np.min(tr.result.train_loss))}
        logging.getLogger("learnability").warning(
            "%s: force NRMSE %.3f %%, force max %.2f %%, ZP max %.3f pp", path, 100 * t["force_nrmse"],
            100 * t["force_max_error"], t["volume_zp_max_error_pp"])
    provenance.write(out, a.out)


if __name__ == "__main__":
    main()
