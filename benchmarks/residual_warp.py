"""Screening: a residual time warp on one ZP volume block.

The curve is mean + c1 Phi1 + R(c2 Phi2, w): a smooth part on the fixed grid (the leading
``--smooth-modes`` POD modes, unwarped) plus a residual curve read at warped positions
(``oomech.surrogate.warp``, the warp the package trains with). The warp then moves only
what the smooth part leaves, the kinks, instead of the curve's depth (a warp of the whole
curve, ``benchmarks/warped_block.py``, aligned the depth and did not help the cycles).
The network predicts c1, c2 and the warp logits; Phi1, Phi2 (started from the training
POD) and the mean are learned too, unless ``--fixed-basis``; the same training as warped_block.py (an ensemble of
MLPs, full-batch AdamW, lr 3e-3 -> 3e-5, early stopping on the validation split).
Reported: the largest ZP error per sample (pp, ensemble mean) over the validation, test
and training samples, their median and how many are above 0.3 pp.

Run: python benchmarks/residual_warp.py [--block compression_cyclic] [--smooth-modes 8]
         [--members 3] [--width 128] [--epochs 6000] [--threads 1] [--seed 0] [--fixed-basis]
         [--segments protocol|whole] [--knots 8]
         [--out benchmarks/residual_warp_BLOCK.json]
"""
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))     # warped_block beside it
import warped_block as wb  # noqa: E402

from oomech import provenance


def fit_resid(U, Y, Uv, Yv, mean, basis, r1, bps, a, seed):
    import torch

    from oomech.surrogate import network, warp
    torch.manual_seed(seed)
    dt = torch.float64
    x, y = torch.as_tensor(U, dtype=dt), torch.as_tensor(Y, dtype=dt)
    xv, yv = torch.as_tensor(Uv, dtype=dt), torch.as_tensor(Yv, dtype=dt)
    M, r = a.members, basis.shape[0]
    n_w = (len(bps) - 1) * a.knots
    sizes = (x.shape[1],) + (a.width,) * a.depth + (r1 + r + n_w,)
    params = network.glorot_layers(sizes, M)
    with torch.no_grad():
        params[-2][..., r1 + r:] = 0.0
    Phi1 = torch.as_tensor(basis[:r1], dtype=dt).clone().requires_grad_(a.learn_basis)
    Phi2 = torch.as_tensor(basis, dtype=dt).clone().requires_grad_(a.learn_basis)
    mu = torch.as_tensor(mean, dtype=dt).clone().requires_grad_(a.learn_basis)
    train_vars = params + ([Phi1, Phi2, mu] if a.learn_basis else [])
    opt = torch.optim.AdamW(train_vars, lr=3e-3, weight_decay=1e-7)
    sched = torch.optim.lr_scheduler.ExponentialLR(opt, (1e-2) ** (1.0 / a.epochs))

    def fwd(inp):
        h = network.forward(params, inp)
        smooth = mu + h[..., :r1] @ Phi1
        resid = h[..., r1:r1 + r] @ Phi2
        pos = warp.positions_torch(h[..., r1 + r:], bps, a.knots, resid.shape[-1])
        return smooth + warp.read_at_torch(resid, pos)

    best, best_ep = torch.full((M,), np.inf, dtype=dt), np.zeros(M, int)
    states = [None] * M
    for ep in range(a.epochs):
        opt.zero_grad()
        loss = ((fwd(x) - y) ** 2).mean(dim=(1, 2))
        loss.sum().backward()
        opt.step(); sched.step()
        with torch.no_grad():
            v = ((fwd(xv) - yv) ** 2).mean(dim=(1, 2))
            for m in torch.nonzero(v < best).flatten().tolist():
                best[m] = v[m]; best_ep[m] = ep
                states[m] = [t.detach()[m].clone() if t.dim() == 3 else t.detach().clone() for t in train_vars]
        if ep - best_ep.max() > 600:
            break
        if ep % 500 == 0:
            print(f"epoch {ep}: train {float(loss.mean()):.3g}, validation {float(v.mean()):.3g} pp^2", flush=True)

    def predict(inp):
        outs = []
        with torch.no_grad():
            for m in range(M):
                for t, s in zip(train_vars, states[m]):
                    if t.dim() == 3:
                        t[m] = s
                    else:
                        t.copy_(s)
                outs.append(fwd(torch.as_tensor(inp, dtype=dt))[m].numpy())
        return np.mean(outs, axis=0)
    return predict, ep + 1


def main():
    import argparse

    import torch

    from oomech.datasets import store
    from oomech.surrogate import curves, modelfile
    ap = argparse.ArgumentParser()
    ap.add_argument("--block", default="compression_cyclic")
    ap.add_argument("--members", type=int, default=3)
    ap.add_argument("--epochs", type=int, default=6000)
    ap.add_argument("--modes", type=int, default=40)
    ap.add_argument("--smooth-modes", type=int, default=8)
    ap.add_argument("--knots", type=int, default=8)
    ap.add_argument("--width", type=int, default=128)
    ap.add_argument("--depth", type=int, default=5)
    ap.add_argument("--segments", choices=("protocol", "whole"), default="protocol",
                    help="warp each protocol segment onto itself (the ramp's end fixed), or the "
                         "whole curve as one segment (kinks may cross the ramp's end)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--fixed-basis", dest="learn_basis", action="store_false",
                    help="keep the training POD's basis and mean (the package's surrogate does)")
    ap.add_argument("--out", default=None, help="default benchmarks/residual_warp_BLOCK.json")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    cs = curves.from_campaign(store.open_campaign(wb.CAMPAIGN))
    key = (a.block, "volume_zp")
    Y = 100.0 * cs.blocks[key]
    model = modelfile.load(wb.MODEL)
    U = model.box.to_unit(cs.X)
    tr, va, te = (cs.split == s for s in ("train", "validation", "test"))
    mean = Y[tr].mean(0)
    _, _, Vt = np.linalg.svd(Y[tr] - mean, full_matrices=False)
    bps = [int(b) for b in cs.breakpoints[a.block]]
    if a.segments == "whole":
        bps = [bps[0], bps[-1]]
    t0 = time.perf_counter()
    pred, ep = fit_resid(U[tr], Y[tr], U[va], Y[va], mean, Vt[:a.modes], a.smooth_modes, bps, a, a.seed)
    P = pred(U)
    out = a.out or f"benchmarks/residual_warp_{a.block}.json"
    res = {"campaign": wb.CAMPAIGN, "args": {k: v for k, v in vars(a).items() if k != "out"},
           "n_train": int(tr.sum()), "seconds": time.perf_counter() - t0, "epochs": ep}
    for s, m in (("validation", va), ("test", te), ("train", tr)):
        e = np.abs(P[m] - Y[m]).max(1)
        res[s] = {"max_pp": float(e.max()), "median_pp": float(np.median(e)), "above_goal": int((e > 0.3).sum())}
    print(json.dumps(res), flush=True)
    provenance.write(res, out)


if __name__ == "__main__":
    main()
