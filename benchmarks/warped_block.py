"""Screening: does a learned, parameter-dependent time warp help the surrogate follow the
ZP volume kinks?

One output block (default: compression relaxation, ZP volume) of the gridded reference
campaign, two regressions trained the same way (an ensemble of MLPs, full-batch AdamW with
the committed model's learning-rate schedule, early stopping on the validation split):

* ``fixed``: the network predicts the block's POD coefficients on the fixed grid (the
  committed design, here for this block alone);
* ``warped``: the same network also predicts a monotone piecewise-linear warp of each
  protocol segment (``--knots`` pieces, endpoints and breakpoints fixed, the identity at
  zero output), and the curve is the POD reconstruction (basis learnable, started from the
  training POD) read at the warped grid positions (``oomech.surrogate.warp``, the arithmetic
  the package trains and predicts with), so a kink whose time moves with the
  parameters can move without being smoothed. The loss is the mean squared curve error
  in both.

Reported per variant: the largest ZP error (pp, ensemble mean) over the validation and the
test samples, their median, and how many are above the goal. One block only; the
committed model shares its network with the other eleven blocks, so its own numbers on
this block are reported beside them.

Run: python benchmarks/warped_block.py [--block compression_relaxation] [--members 3]
         [--epochs 6000] [--modes 40] [--knots 8] [--width 256] [--threads 1]
         [--variants fixed,warped,warm] [--warm-epochs 2000 --warm-lr 3e-4]
         [--out benchmarks/warped_block_BLOCK.json]
(committed: --width 128 --members 3 for compression_relaxation, compression_cyclic and
indentation_relaxation, one run each, 1 thread each, two at a time)
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from oomech import provenance

CAMPAIGN = "datasets/reference/gridded/run/campaign.nc"
MODEL = "datasets/reference/gridded/surrogate.npz"


def fit(U, Y, Uv, Yv, mean, basis, warped, bps, a, seed, start=None):
    """Train one variant; ``start``: the best states of a fixed-grid run to continue from
    (the warp outputs start at zero, so at the identity; lr and epochs from --warm-*)."""
    import torch

    from oomech.surrogate import network, warp

    torch.manual_seed(seed)
    dt = torch.float64
    x, y = torch.as_tensor(U, dtype=dt), torch.as_tensor(Y, dtype=dt)
    xv, yv = torch.as_tensor(Uv, dtype=dt), torch.as_tensor(Yv, dtype=dt)
    M, r = a.members, basis.shape[0]
    n_w = (len(bps) - 1) * a.knots if warped else 0
    sizes = (x.shape[1],) + (a.width,) * a.depth + (r + n_w,)
    params = network.glorot_layers(sizes, M)
    with torch.no_grad():                     # start at the identity warp
        if n_w:
            params[-2][..., r:] = 0.0
        if start is not None:                 # every member from its own best fixed-grid state
            for m, st in enumerate(start):
                for t, v in zip(params, st):
                    t[m, ..., :v.shape[-1]] = v
                    if t is params[-2] or t is params[-1]:
                        t[m, ..., v.shape[-1]:] = 0.0
    Phi = torch.as_tensor(basis, dtype=dt).clone().requires_grad_(warped and a.learn_basis)
    mu = torch.as_tensor(mean, dtype=dt).clone().requires_grad_(warped and a.learn_basis)
    train_vars = params + ([Phi, mu] if warped and a.learn_basis else [])
    lr0, lr1, epochs = (3e-3, 3e-5, a.epochs) if start is None else (a.warm_lr, a.warm_lr / 100, a.warm_epochs)
    opt = torch.optim.AdamW(train_vars, lr=lr0, weight_decay=1e-7)
    sched = torch.optim.lr_scheduler.ExponentialLR(opt, (lr1 / lr0) ** (1.0 / epochs))

    def fwd(inp):
        h = network.forward(params, inp)
        R = mu + h[..., :r] @ Phi                                       # (M, n, T)
        if n_w:
            R = warp.read_at_torch(R, warp.positions_torch(h[..., r:], bps, a.knots, R.shape[-1]))
        return R

    best, best_ep = torch.full((M,), np.inf, dtype=dt), np.zeros(M, int)
    states = [None] * M
    for ep in range(epochs):
        opt.zero_grad()
        loss = ((fwd(x) - y) ** 2).mean(dim=(1, 2))
        loss.sum().backward()
        opt.step()
        sched.step()
        with torch.no_grad():
            v = ((fwd(xv) - yv) ** 2).mean(dim=(1, 2))
            for m in torch.nonzero(v < best).flatten().tolist():
                best[m] = v[m]
                best_ep[m] = ep
                states[m] = [t.detach()[m].clone() if t.dim() == 3 else t.detach().clone() for t in train_vars]
        if ep - best_ep.max() > 600:
            break
    # evaluate each member at its best state
    def predict(inp):
        outs = []
        with torch.no_grad():
            saved = [t.detach().clone() for t in train_vars]
            for m in range(M):
                for t, s in zip(train_vars, states[m]):
                    if t.dim() == 3:
                        t[m] = s
                    else:
                        t.copy_(s)
                outs.append(fwd(torch.as_tensor(inp, dtype=dt))[m].numpy())
            for t, s in zip(train_vars, saved):
                t.copy_(s)
        return np.mean(outs, axis=0)
    return predict, int(ep + 1), [st[:len(params)] for st in states]


def main(argv=None):
    import torch

    from oomech.datasets import store
    from oomech.surrogate import curves, modelfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--block", default="compression_relaxation")
    ap.add_argument("--members", type=int, default=3)
    ap.add_argument("--epochs", type=int, default=6000)
    ap.add_argument("--modes", type=int, default=40)
    ap.add_argument("--knots", type=int, default=8)
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--depth", type=int, default=5)
    ap.add_argument("--fixed-basis", dest="learn_basis", action="store_false")
    ap.add_argument("--variants", default="fixed,warped",
                    help="fixed, warped (trained jointly from the start) and warm (warped, continued "
                         "from the fixed run's best states; needs fixed first)")
    ap.add_argument("--warm-epochs", dest="warm_epochs", type=int, default=2000)
    ap.add_argument("--warm-lr", dest="warm_lr", type=float, default=3e-4)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--goal", type=float, default=0.3)
    ap.add_argument("--out", default="benchmarks/warped_block.json")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    cs = curves.from_campaign(store.open_campaign(CAMPAIGN))
    model = modelfile.load(MODEL)
    key = (a.block, "volume_zp")
    U = model.box.to_unit(cs.X)
    Y = 100.0 * cs.blocks[key]                       # percent of the initial volume
    tr, va, te = (cs.split == s for s in ("train", "validation", "test"))
    mean = Y[tr].mean(0)
    _, sv, Vt = np.linalg.svd(Y[tr] - mean, full_matrices=False)
    basis = Vt[:a.modes]
    bps = [int(b) for b in cs.breakpoints[a.block]]
    committed = 100.0 * model.predict(cs.X, spread=False, check=False, precision="float64")[key]

    def score(P, mask):
        e = np.abs(P[mask] - Y[mask]).max(1)
        return {"max_pp": float(e.max()), "median_pp": float(np.median(e)), "above_goal": int(np.sum(e > a.goal)),
                "samples": int(mask.sum())}

    out = {"block": a.block, "campaign": CAMPAIGN, "n_train": int(tr.sum()), "members": a.members,
           "epochs": a.epochs, "modes": a.modes, "knots": a.knots, "hidden": [a.width] * a.depth,
           "learn_basis": a.learn_basis, "goal_pp": a.goal,
           "warm": {"epochs": a.warm_epochs, "lr": a.warm_lr} if "warm" in a.variants else None,
           "committed_model": {s: score(committed, m) for s, m in (("validation", va), ("test", te), ("train", tr))},
           "variants": {}}
    fixed_states = None
    for name in a.variants.split(","):
        if name == "warm" and fixed_states is None:
            raise SystemExit("--variants: warm continues from the fixed run; list fixed before it")
        t0 = time.perf_counter()
        pred, epochs, states = fit(U[tr], Y[tr], U[va], Y[va], mean, basis, name != "fixed", bps, a, seed=0,
                                   start=fixed_states if name == "warm" else None)
        if name == "fixed":
            fixed_states = states
        P = pred(U)
        out["variants"][name] = {"seconds": time.perf_counter() - t0, "epochs": epochs,
                                 **{s: score(P, m) for s, m in (("validation", va), ("test", te), ("train", tr))}}
        r = out["variants"][name]
        print(f"{name}: {r['seconds']:.0f} s; validation max {r['validation']['max_pp']:.3f} "
              f"median {r['validation']['median_pp']:.3f}; test max {r['test']['max_pp']:.3f} "
              f"median {r['test']['median_pp']:.3f}; train max {r['train']['max_pp']:.3f}", flush=True)
    c = out["committed_model"]
    print(f"committed: validation max {c['validation']['max_pp']:.3f} median {c['validation']['median_pp']:.3f}; "
          f"test max {c['test']['max_pp']:.3f} median {c['test']['median_pp']:.3f}")
    provenance.write(out, a.out)


if __name__ == "__main__":
    main()
