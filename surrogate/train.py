"""Training workflow: curve POD on the training split, an MLP ensemble on the coefficients,
early stopping on the validation split, metrics on the test split.

Free functions that return named results and never modify their inputs.
"""
from __future__ import annotations

import dataclasses
import logging
import time

import numpy as np

import oomech
from oomech.datasets.spec import label_of
from oomech.errors import InputError
from oomech.surrogate import curvepod, metrics, network, warp
from oomech.surrogate.curves import CurveSet
from oomech.surrogate.gp import fit_gp
from oomech.surrogate.model import Surrogate

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class TrainOptions:
    energy: float = 1.0 - 1e-7        # POD energy kept per block
    max_modes: int = 40
    train_size: int | None = None     # use only the first N training samples (learning curves)
    config: network.TrainConfig = network.TrainConfig()
    #: per quantity (name, scale floor, RMS truncation tolerance) in the curves' units
    #: (curvepod.fit_curve_pod): the ZP volume V/V0 varies by tens of percent, the OP's of
    #: the incompressible ooplasm by about 1e-6, which is fitted to 1e-5 (0.001 pp) and no further
    floors: tuple = (("volume_op", 1e-3, 1e-5),)
    #: learned time warps (:mod:`oomech.surrogate.warp`): pieces per protocol segment
    #: (0: none) and the blocks warped, by quantity or as tag/quantity. Screened on the
    #: reference campaign (benchmarks/warped_block_*.json, 8 pieces): the held-out ZP
    #: maxima of the relaxation protocols fall 2-6 times, those of the compression cycle
    #: (431 points, 27 per piece) rise, so the relaxations' ZP blocks are the default
    warp_knots: int = 0
    warp_quantities: tuple = ("compression_relaxation/volume_zp", "indentation_relaxation/volume_zp")
    #: blocks warped as a residual (:mod:`oomech.surrogate.warp`; these take precedence over
    #: ``warp_quantities``): the leading ``smooth_modes`` POD modes stay on the fixed grid and
    #: the warp reads the rest (benchmarks/residual_warp_screen.json: the cycles' ZP blocks)
    residual_warp_quantities: tuple = ()
    smooth_modes: int = 8

    def check(self) -> "TrainOptions":
        if not (isinstance(self.warp_knots, int) and not isinstance(self.warp_knots, bool)
                and 0 <= self.warp_knots <= 64):
            raise InputError("warp_knots", f"allowed range is integers in [0, 64], got {self.warp_knots!r}")
        if not (isinstance(self.smooth_modes, int) and not isinstance(self.smooth_modes, bool)
                and 1 <= self.smooth_modes <= self.max_modes):
            raise InputError("smooth_modes", f"allowed range is integers in [1, {self.max_modes}] (max_modes), "
                                             f"got {self.smooth_modes!r}")
        return self

    def floor(self, quantity):
        return next(((f, a) for q, f, a in self.floors if q == quantity), (0.0, 0.0))


@dataclasses.dataclass(frozen=True)
class Trained:
    model: object                     # Surrogate
    result: network.TrainResult
    validation: dict                  # metrics.summary on the validation split
    test: dict                        # metrics.summary on the test split
    seconds: float


def training_split(cs: CurveSet, train_size: int | None = None):
    tr, va, te = cs.where("train"), cs.where("validation"), cs.where("test")
    if train_size is not None:
        if not 2 <= train_size <= tr.n:
            raise InputError("train_size", f"allowed range is [2, {tr.n}] (training samples), got {train_size}")
        tr = tr.subset(np.arange(tr.n) < train_size)
    if tr.n < 2:
        raise InputError("dataset", f"needs at least 2 usable training samples, has {tr.n} "
                                    f"({cs.dropped} samples left out as failed or missing)")
    return tr, va, te


def fit_pods(tr: CurveSet, keys, options: TrainOptions):
    pods = tuple(curvepod.fit_curve_pod(tr.blocks[k], options.energy, options.max_modes, *options.floor(k[1]))
                 for k in keys)
    scale = np.concatenate([np.full(p.modes, np.sqrt(p.mean.size)) for p in pods])
    return pods, scale


def encode(cs: CurveSet, keys, pods, scale) -> np.ndarray:
    return np.concatenate([p.encode(cs.blocks[k]) for k, p in zip(keys, pods)], axis=1) / scale


def decode(C, keys, pods) -> dict:
    out, a = {}, 0
    for k, p in zip(keys, pods):
        out[k] = p.decode(C[:, a:a + p.modes])
        a += p.modes
    return out


def train(cs: CurveSet, options: TrainOptions = TrainOptions(), progress=None, start=None) -> Trained:
    """Train a surrogate on ``cs``'s training split (early stopping on its validation
    split). ``start``: a surrogate trained on the same curves with the same POD options
    (its coefficient scaling must match) to continue from instead of a random start; blocks
    that ``options`` warps and ``start`` did not begin at the identity warp, so training
    continues from ``start``'s curves (e.g. the cycles' warps added to a model whose
    relaxations were warped from the start, with a smaller learning rate)."""
    t0 = time.perf_counter()
    options.check()
    tr, va, te = training_split(cs, options.train_size)
    keys = tuple(cs.blocks)
    pods, scale = fit_pods(tr, keys, options)
    quantities = {q for _, q in keys}
    for field in ("warp_quantities", "residual_warp_quantities"):
        bad = [s for s in getattr(options, field) if s.rsplit("/", 1)[-1] not in quantities]
        if options.warp_knots and bad:          # a protocol the campaign lacks just selects no block
            raise InputError(field, f"must name output quantities ({', '.join(sorted(quantities))}) "
                                    f"or tag/quantity blocks, got {', '.join(bad)}")
    selection = tuple(options.warp_quantities) + tuple(options.residual_warp_quantities)
    wl = warp.layout(keys, cs.breakpoints, selection, options.warp_knots, start=int(scale.size))
    rl = warp.residual_layout(keys, [p.modes for p in pods], options.residual_warp_quantities, options.smooth_modes,
                              options.warp_knots, start=warp.n_outputs(scale.size, wl))
    if options.warp_knots and not wl:
        log.warning("warp_quantities %s select no block of this campaign: trained without warps",
                    ", ".join(selection))
    init = None if start is None else _start_from(start, keys, scale, wl, rl, options)
    if wl:
        head, n_out = _warp_head(keys, pods, scale, cs.breakpoints, wl, rl, options.warp_knots)
        U, O = tr.box.to_unit(tr.X), warped_targets(tr, keys, pods, scale, wl)
        Uv, Ov = (va.box.to_unit(va.X), warped_targets(va, keys, pods, scale, wl)) if va.n else (U, O)
        res = network.train_ensemble(U, O, Uv, Ov, options.config, progress, head=head, n_out=n_out,
                                     zero_from=int(scale.size), init=init)
    else:
        U, O = tr.box.to_unit(tr.X), encode(tr, keys, pods, scale)
        Uv, Ov = (va.box.to_unit(va.X), encode(va, keys, pods, scale)) if va.n else (U, O)
        res = network.train_ensemble(U, O, Uv, Ov, options.config, progress, init=init)
    protocols = {}
    for tag, (case, label) in cs.protocols.items():
        ps = next(p for p in cs.spec["protocols"] if label_of(p) == label)
        protocols[tag] = {"case": case, "label": label, "kind": ps["kind"], "options": [list(o) for o in ps["options"]]}
    model = Surrogate(cs.box, keys, pods, scale, res.ensemble, dict(cs.phase), dict(cs.breakpoints), protocols,
                      {k: float(v) for k, v in cs.spec.get("fixed", [])}, {},
                      warp_knots=options.warp_knots if wl else 0,
                      warp_quantities=tuple(options.warp_quantities) if wl else (),
                      residual_quantities=tuple(options.residual_warp_quantities) if rl else (),
                      smooth_modes=options.smooth_modes if rl else 0)
    val = evaluate(model, va) if va.n else {}
    scales, spread = {}, {}
    if va.n and res.ensemble.members > 1:
        model, raw = scale_spread(model, va)
        scales, spread["validation_unscaled"] = dict(model.spread_scale), raw
    tst = evaluate(model, te) if te.n else {}
    if te.n and res.ensemble.members > 1:
        spread["test"] = metrics.spread_calibration(model.predict(te.X, spread=True, check=False, precision="float64"),
                                                     te.blocks)
    import torch
    meta = {"dataset_hash": cs.spec_hash, "campaign": cs.spec.get("name"), "versions": {
        "oomech": oomech.__version__, "torch": torch.__version__, "numpy": np.__version__},
        "n_train": int(tr.n), "n_validation": int(va.n), "n_test": int(te.n), "dropped_samples": int(cs.dropped),
        "added_campaigns": [{"campaign": n, "dataset_hash": h, "samples": k} for n, h, k in cs.added],
        "modes": {f"{t}/{q}": int(p.modes) for (t, q), p in zip(keys, pods)},
        "config": dataclasses.asdict(options.config) | {"energy": options.energy, "max_modes": options.max_modes,
                                                         "floors": [list(f) for f in options.floors],
                                                         "warp_knots": options.warp_knots,
                                                         "warp_quantities": list(options.warp_quantities),
                                                         "residual_warp_quantities": list(options.residual_warp_quantities),
                                                         "smooth_modes": options.smooth_modes},
        "epochs": int(res.train_loss.shape[0]), "best_epoch": [int(e) for e in res.best_epoch],
        # a continued training: what it continued from (its own recipe and epochs)
        "start": None if start is None else {k: start.meta.get(k) for k in ("config", "epochs", "start", "dataset_hash")},
        "train_seconds": res.seconds, "validation": val, "test": tst, "spread_scale": scales,
        "spread_calibration": spread,
        # the FOM the model emulates: the campaign's mesh level and solver table ({}: defaults)
        "fom": {"mesh": cs.spec.get("mesh"), "solver": {str(k): v for k, v in cs.spec.get("solver", [])},
                "revision": int(cs.fom_revision),
                "steps": {str(k): v for k, v in cs.spec.get("steps", [])}}}
    model = dataclasses.replace(model, meta=meta)
    return Trained(model, res, val, tst, time.perf_counter() - t0)


def _start_from(start, keys, scale, wl, rl, options: TrainOptions):
    """``start``'s ensemble with its outputs placed where this training's layout has them:
    the coefficients first, then its warp logits and smooth coefficients at their blocks'
    new columns (a block warped now but not in ``start`` gets zero weights: the identity
    warp, and for a residual warp no smooth part, which is the plain POD expansion). A
    block ``start`` warps must be warped the same way (whole or residual) now."""
    if tuple(start.blocks) != tuple(keys) or start.coef_scale.shape != scale.shape \
            or not np.allclose(start.coef_scale, scale):
        raise InputError("start", "the model to continue from has other blocks or POD modes than this training "
                                  "(train it on the same campaign with the same POD options)")
    if start.warp_layout and start.warp_knots != options.warp_knots:
        raise InputError("start", f"the model to continue from has {start.warp_knots} warp pieces per segment, "
                                  f"this training {options.warp_knots}")
    new, new_r = dict(wl), dict(rl)
    cols = list(range(scale.size))
    old_r = dict(start.residual_layout)
    for b, sl in start.warp_layout:
        if b not in new:
            raise InputError("start", f"the model to continue from warps {'/'.join(start.blocks[b])}, "
                                      "which warp_quantities leaves out")
        if (b in old_r) != (b in new_r):
            kinds = ("as a residual", "whole") if b in old_r else ("whole", "as a residual")
            raise InputError("start", f"the model to continue from warps {'/'.join(start.blocks[b])} {kinds[0]}, "
                                      f"this training {kinds[1]}")
        cols += list(range(new[b].start, new[b].stop))
    for b, sl in start.residual_layout:
        if sl.stop - sl.start != new_r[b].stop - new_r[b].start:
            raise InputError("start", f"the model to continue from keeps {start.smooth_modes} smooth modes, "
                                      f"this training {options.smooth_modes}")
        cols += list(range(new_r[b].start, new_r[b].stop))
    hidden = tuple(int(W.shape[2]) for W, _ in start.ensemble.layers[:-1])
    if hidden != tuple(options.config.hidden) or start.ensemble.members != options.config.members:
        raise InputError("start", f"the model to continue from has {start.ensemble.members} members of hidden "
                                  f"layers {hidden}, this training {options.config.members} of "
                                  f"{tuple(options.config.hidden)}")
    return start.ensemble.with_outputs(warp.n_outputs(scale.size, wl, rl), cols)


def warped_targets(cs: CurveSet, keys, pods, scale, wl) -> np.ndarray:
    """Training targets with learned warps: per block in order, the scaled POD
    coefficients (as :func:`encode`), or for a warped block its scaled curve
    ((Y - mean) / scale / sqrt(points), the same weight per block in the loss)."""
    warped = {b for b, _ in wl}
    cols = []
    for b, (k, p) in enumerate(zip(keys, pods)):
        if b in warped:
            cols.append((np.asarray(cs.blocks[k], float) - p.mean) / p.scale / np.sqrt(p.mean.size))
        else:
            cols.append(p.encode(cs.blocks[k]) / np.sqrt(p.mean.size))
    return np.concatenate(cols, axis=1)


def _warp_head(keys, pods, scale, breakpoints, wl, rl, knots):
    """(torch head mapping network outputs to :func:`warped_targets`' columns, outputs);
    the same arithmetic as :meth:`Surrogate._warped` (a test checks that they agree)."""
    import torch

    logits, smooth = dict(wl), dict(rl)
    sl, a = [], 0
    for p in pods:
        sl.append(slice(a, a + p.modes))
        a += p.modes
    consts = {b: (torch.as_tensor(pods[b].basis), torch.as_tensor(pods[b].mean / pods[b].scale),
                  float(np.sqrt(pods[b].mean.size))) for b in logits}
    cs_t = torch.as_tensor(scale)

    def head(h):
        parts = []
        for b, (k, p) in enumerate(zip(keys, pods)):
            if b not in logits:
                parts.append(h[..., sl[b]])
                continue
            basis, m_s, root = consts[b]
            R = (h[..., sl[b]] * cs_t[sl[b]]) @ basis                # (M, n, P): curve / scale - mean
            if b not in smooth:                                       # the whole curve is warped
                R = R + m_s
            pos = warp.positions_torch(h[..., logits[b]], breakpoints[k[0]], knots, p.mean.size)
            V = warp.read_at_torch(R, pos)
            if b in smooth:                                           # plus the smooth part, unwarped
                s = smooth[b]
                parts.append(V / root + h[..., s] @ basis[:s.stop - s.start])
            else:
                parts.append((V - m_s) / root)
        return torch.cat(parts, -1)
    return head, warp.n_outputs(scale.size, wl, rl)


def scale_spread(model, cs: CurveSet):
    """(copy of ``model`` whose spread is scaled to the errors' size on ``cs``, the
    spread calibration before scaling): per quantity the factor is the RMS of error /
    spread over every point of ``cs`` (usually the validation split), so it becomes 1
    there; a quantity predicted exactly (error zero everywhere, e.g. a constant block)
    keeps factor 1."""
    raw = metrics.spread_calibration(model.with_spread_scale({}).predict(cs.X, spread=True, check=False, precision="float64"),
                                     cs.blocks)
    scales = {q: v["rms_z"] for q, v in raw.items() if np.isfinite(v["rms_z"]) and v["rms_z"] > 0}
    return model.with_spread_scale(scales), raw


def evaluate(model, cs: CurveSet) -> dict:
    """Metrics of the ensemble mean on the samples of ``cs``."""
    pred = model.predict(cs.X, spread=False, check=False, precision="float64")
    return metrics.summary({k: pred[k] for k in cs.blocks}, cs.blocks)


# -- baselines on the same split ------------------------------------------------------

def gp_baseline(cs: CurveSet, options: TrainOptions = TrainOptions(), seed: int = 0):
    """GP on curve-POD coefficients; returns (predict(X) -> blocks, fit seconds)."""
    tr, _, _ = training_split(cs, options.train_size)
    keys = tuple(cs.blocks)
    pods, scale = fit_pods(tr, keys, options)
    O = encode(tr, keys, pods, scale)
    sl, a = [], 0
    for p in pods:
        sl.append(slice(a, a + p.modes))
        a += p.modes
    t0 = time.perf_counter()
    gp = fit_gp(tr.box.to_unit(tr.X), O, sl, seed=seed)
    secs = time.perf_counter() - t0

    def predict(X):
        m, _ = gp(tr.box.to_unit(X))
        return decode(m * scale, keys, pods)
    return predict, secs
