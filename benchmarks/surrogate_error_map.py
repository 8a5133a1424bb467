"""Where in the parameter box the surrogate misses the ZP volume goal, and whether its
ensemble spread knows.

For every sample of the chosen splits (default: validation and test, the held-out ones)
the largest ZP volume error over the four protocols (pp) is computed with the ensemble
mean, and the largest reported spread with it. Reported: how many held-out samples are
above the goal; the mean and maximum of those per-sample maxima in each fifth of every
input's unit range (all usable samples for the mean, held-out ones for the maximum); the
rank correlation (Spearman) between a sample's largest spread and its largest error and
how many of the k largest errors are among the k largest spreads (can the spread steer
where new FOM samples go?); and the worst held-out samples with their unit coordinates.

Run: python benchmarks/surrogate_error_map.py [--model datasets/reference/gridded/surrogate.npz]
         [--campaign datasets/reference/gridded/run/campaign.nc] [--goal 0.3]
         [--out benchmarks/surrogate_error_map.json]
"""
from __future__ import annotations

import argparse

import numpy as np

from oomech import provenance

EDGES = (-0.6, -0.2, 0.2, 0.6)      # fifths of the unit range [-1, 1]


def zp_maxima(model, cs):
    """Per sample: the largest ZP error (pp) and the largest reported ZP spread (pp) over
    the ZP blocks, and the block of the error."""
    from oomech.surrogate.metrics import curve_errors

    p = model.predict(cs.X, spread=True, check=False, precision="float64")
    keys = [k for k in model.blocks if k[1] == "volume_zp"]
    E = np.stack([curve_errors(p[k], cs.blocks[k], "volume_zp") for k in keys], axis=1)
    S = np.stack([100.0 * p[k + ("std",)].max(axis=1) for k in keys], axis=1)
    return E.max(axis=1), S.max(axis=1), [keys[j][0] for j in E.argmax(axis=1)]


def by_fifths(U, e_all, held, e_held) -> dict:
    out = {}
    for j in range(U.shape[1]):
        b_all = np.digitize(U[:, j], EDGES)
        b_held = np.digitize(held[:, j], EDGES)
        out[j] = {"mean_pp": [float(e_all[b_all == b].mean()) if np.any(b_all == b) else None for b in range(5)],
                  "held_out_max_pp": [float(e_held[b_held == b].max()) if np.any(b_held == b) else None
                                      for b in range(5)]}
    return out


def main(argv=None):
    from scipy.stats import spearmanr

    from oomech.datasets import store
    from oomech.surrogate import curves, modelfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="datasets/reference/gridded/surrogate.npz")
    ap.add_argument("--campaign", default="datasets/reference/gridded/run/campaign.nc")
    ap.add_argument("--splits", nargs="+", default=["validation", "test"])
    ap.add_argument("--goal", type=float, default=0.3, help="ZP volume max error goal, pp")
    ap.add_argument("--top", type=int, default=8)
    ap.add_argument("--out", default="benchmarks/surrogate_error_map.json")
    a = ap.parse_args(argv)
    model = modelfile.load(a.model)
    cs = curves.from_campaign(store.open_campaign(a.campaign))
    U = model.box.to_unit(cs.X)
    e, s, worst_block = zp_maxima(model, cs)
    held = np.isin(cs.split, a.splits)
    eh, sh = e[held], s[held]
    rho = spearmanr(sh, eh)
    k = min(a.top, int(held.sum()))
    top_e, top_s = set(np.argsort(eh)[::-1][:k]), set(np.argsort(sh)[::-1][:k])
    fifths = by_fifths(U, e, U[held], eh)
    order = np.argsort(eh)[::-1][:k]
    idx = np.flatnonzero(held)
    out = {"model": a.model, "campaign": a.campaign, "dataset_hash": model.meta.get("dataset_hash"),
           "splits": a.splits, "goal_pp": a.goal, "inputs": list(model.box.names),
           "held_out_samples": int(held.sum()), "held_out_above_goal": int(np.sum(eh > a.goal)),
           "held_out_max_pp": float(eh.max()), "held_out_median_pp": float(np.median(eh)),
           "train_max_pp": float(e[cs.split == "train"].max()) if np.any(cs.split == "train") else None,
           "spread_vs_error": {"spearman": float(rho.statistic), "p_value": float(rho.pvalue),
                               f"top_{k}_errors_among_top_{k}_spreads": len(top_e & top_s)},
           "by_input_fifths": {model.box.names[j]: v for j, v in fifths.items()},
           "worst_held_out": [{"sample": int(cs.sample[idx[i]]), "split": str(cs.split[idx[i]]),
                               "max_error_pp": float(eh[i]), "max_spread_pp": float(sh[i]),
                               "protocol": worst_block[idx[i]], "unit_inputs": [round(float(x), 3) for x in U[idx[i]]]}
                              for i in order]}
    provenance.write(out, a.out)
    print(f"held out: {out['held_out_above_goal']} of {out['held_out_samples']} samples above {a.goal} pp "
          f"(max {out['held_out_max_pp']:.2f}, median {out['held_out_median_pp']:.2f} pp); spread vs error "
          f"Spearman {rho.statistic:.2f}, {len(top_e & top_s)} of the {k} largest errors among the {k} largest spreads")
    for name, v in out["by_input_fifths"].items():
        print(f"  {name:>6}: mean " + " ".join(f"{x:.2f}" for x in v["mean_pp"])
              + "  held-out max " + " ".join("-" if x is None else f"{x:.2f}" for x in v["held_out_max_pp"]))


if __name__ == "__main__":
    main()
