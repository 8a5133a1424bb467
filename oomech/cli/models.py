"""``oomech surrogate train | predict`` and ``oomech rom build``: the fast models."""
from __future__ import annotations

import dataclasses
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

from oomech import io
from oomech.cli.common import float_assignments
from oomech.datasets import store
from oomech.errors import InputError
from oomech.progress import Progress, epoch_progress
from oomech.rom import galerkin, regression
from oomech.rom import modelfile as rom_modelfile
from oomech.surrogate import curves, history, modelfile, network, train

log = logging.getLogger("oomech")


def cmd_surrogate_train(args) -> int:
    if args.history:
        return _train_history(args)


    from oomech.reports import learning

    try:
        hidden = network.TrainConfig.hidden if args.hidden is None else tuple(int(h) for h in args.hidden.split(","))
    except ValueError:
        raise InputError("--hidden", f"comma-separated layer widths, e.g. 128,128,128; got {args.hidden!r}") from None
    lr_final = args.lr / 100.0 if args.lr_final is None else args.lr_final
    if not 0.0 < lr_final <= args.lr:
        raise InputError("--lr-final", f"allowed range is (0, --lr = {args.lr:g}], got {lr_final!r}")
    cfg = network.TrainConfig(members=args.members, hidden=hidden, max_epochs=args.epochs, seed=args.seed,
                              lr=args.lr, lr_final=lr_final, loss_power=args.loss_power).check()
    out = Path(args.out)
    if out.suffix != ".npz":
        raise InputError("--out", f"the model file must end in .npz, got {out.name!r}")
    cs = curves.from_campaign(store.open_campaign(args.dataset))
    extra = [curves.from_campaign(store.open_campaign(p)) for p in args.add_train or []]
    if extra:
        if any(np.any(e.split != "train") for e in extra):
            raise InputError("--add-train", "campaigns added for training must hold training samples only "
                                            "(split = [1, 0, 0], as 'oomech dataset enrich' writes them)")
        cs = curves.combine(cs, *extra)
    wq = {} if args.warp_quantities is None else {"warp_quantities": tuple(filter(None, args.warp_quantities.split(",")))}
    if args.residual_warp:
        wq["residual_warp_quantities"] = tuple(filter(None, args.residual_warp.split(",")))
    if args.smooth_modes is not None:
        wq["smooth_modes"] = args.smooth_modes
    opts = train.TrainOptions(train_size=args.train_size, config=cfg, warp_knots=args.warp_knots, **wq).check()
    start = None if args.start is None else modelfile.load(args.start)
    with Progress("surrogate train", None, "epochs") as bar:
        tr = train.train(cs, opts, progress=None if args.quiet else epoch_progress(bar), start=start)
    if not args.quiet:
        sys.stderr.write("\n")
    from oomech.pipeline import sha256_file
    shas = {"campaign_sha": sha256_file(args.dataset)}
    if extra:
        shas["added_campaigns"] = [a | {"campaign_sha": sha256_file(p)}
                                   for a, p in zip(tr.model.meta["added_campaigns"], args.add_train)]
    tr = dataclasses.replace(tr, model=dataclasses.replace(tr.model, meta=tr.model.meta | shas))
    lc = learning.learning_dataset(tr.result)
    stem = out.with_suffix("")
    io.write_netcdf(lc, f"{stem}_learning.nc")
    learning.learning_figure(lc, f"{stem}_learning.png")
    modelfile.save(tr.model, out)
    m = tr.model.meta
    print(f"trained {cfg.members} members on {m['n_train']} samples ({m['dropped_samples']} left out"
          + (f"; {sum(a['samples'] for a in m['added_campaigns'])} from added campaigns" if extra else "") + "), "
          f"{m['epochs']} epochs, {tr.result.seconds:.1f} s")
    for split, res in (("validation", tr.validation), ("test", tr.test)):
        if res:
            print(f"  {split}: force NRMSE {100 * res['force_nrmse']:.3f} %, force max error "
                  f"{100 * res['force_max_error']:.3f} %, ZP volume max error {res['volume_zp_max_error_pp']:.3f} pp")
    print(f"wrote {out}, {stem}_learning.nc and .png")
    if args.metrics:
        io.write_json(json.loads(json.dumps(m)), args.metrics)
    return 0


def _train_history(args) -> int:
    out = Path(args.out)
    if out.suffix != ".npz":
        raise InputError("--out", f"the model file must end in .npz, got {out.name!r}")
    hidden = 64 if args.hidden is None else args.hidden
    if not str(hidden).isdigit() or not 1 <= int(hidden) <= 4096:
        raise InputError("--hidden", f"one width in [1, 4096] for the history model, got {args.hidden!r}")
    cfg = history.HistoryConfig(members=args.members, hidden=int(hidden), max_epochs=args.epochs, seed=args.seed,
                                lr=args.lr)
    model, m = history.train_campaign(store.open_campaign(args.dataset), cfg)
    model.save(out)
    print(f"trained {cfg.members} members on {m['n_train']} histories")
    for split in ("validation", "test"):
        r = m[split]
        if r:
            print(f"  {split}: force NRMSE median {100 * r['force_nrmse_median']:.3f} % (max "
                  f"{100 * r['force_nrmse_max']:.3f} %), ZP volume max error {r['volume_zp_max_error_pp']:.3f} pp")
    print(f"wrote {out}")
    if args.metrics:
        io.write_json(m, args.metrics)
    return 0


def cmd_surrogate_predict(args) -> int:
    if history.is_history_file(args.model):
        return _predict_history(args)
    model = modelfile.load(args.model).with_out_of_box(args.out_of_box)
    values = float_assignments(args.set, "--set")
    tags = [model.tag_for(args.case, args.protocol)] if args.protocol else model.tags
    for tag in tags:
        c, p = model.protocols[tag]["case"], model.protocols[tag]["label"]
        ds = model.to_dataset(c, p, values)
        F, s = ds.force_step.values, ds.force_std.values
        i = int(np.argmax(ds.force.values))
        print(f"{tag}: peak force {ds.force_step.values.max():.4g} uN (spread {s[i]:.2g}), final force {F[-1]:.4g} uN, "
              f"ZP V/V0 at end {ds.volume_zp_step.values[-1]:.4f}" + (f"  [FLAGGED: {ds.attrs['out_of_box']}]"
                                                                     if ds.attrs["out_of_box"] else ""))
        if args.out:
            if len(tags) > 1:
                raise InputError("--out", "writes one case/protocol; give --case and --protocol")
            io.write_netcdf(ds, args.out)
            print(f"wrote {args.out}")
    return 0


def _predict_history(args) -> int:
    if not args.protocol:
        raise InputError("--protocol", "a history model predicts one history: give --protocol FILE or a name")
    ds = history.load(args.model).to_dataset(args.case, args.protocol, float_assignments(args.set, "--set"))
    print(f"{args.case} {ds.attrs['protocol']}: peak force {ds.force_step.values.max():.4g} uN, final force "
          f"{ds.force_step.values[-1]:.4g} uN, ZP V/V0 at end {ds.volume_zp_step.values[-1]:.4f}")
    if args.out:
        io.write_netcdf(ds, args.out)
        print(f"wrote {args.out}")
    return 0


def cmd_rom_build(args) -> int:
    snap = regression.load_snapshots(args.dataset, args.case, args.protocol)
    if args.kind == "galerkin":
        return _rom_build_galerkin(args, snap)
    t0 = time.perf_counter()
    model = regression.build(snap, energy=1.0 - args.tolerance, max_modes=args.max_modes)
    secs = time.perf_counter() - t0
    res = {"offline_seconds": secs, "modes": model.meta["modes"], "n_train": model.meta["n_train"]}
    for split in ("validation", "test"):
        part = snap.where(split)
        if part.X.shape[0]:
            res[split] = regression.output_errors(model, part) | regression.field_errors(model, part)
    model = dataclasses.replace(model, meta=model.meta | {"metrics": res})
    rom_modelfile.save(model, args.out)
    _singular_values_png(args.out, {f: (b.singular_values, b.k) for f, b in model.bases.items()},
                         f"POD regression ROM of {model.tag}")
    print(f"POD regression ROM of {model.tag}: modes {model.meta['modes']}, {model.meta['n_train']} training samples, "
          f"built in {secs:.2f} s")
    for split in ("validation", "test"):
        if split in res:
            r = res[split]
            print(f"  {split}: force NRMSE {100 * r['force_nrmse']:.3f} %, force max error {100 * r['force_max_error']:.2f} %, "
                  f"ZP volume max error {r['volume_zp_max_error_pp']:.3f} pp; u error {r['u_regression']:.2e} "
                  f"(projection {r['u_projection']:.2e})")
    if args.metrics:
        io.write_json(json.loads(json.dumps(res)), args.metrics)
    print(f"wrote {args.out}")
    return 0


def _singular_values_png(out, bases, title):
    """The singular-value decay of a ROM's bases beside its file (ROM.singular_values.png)."""
    from oomech.reports.pod import singular_value_figure
    png = Path(out).with_suffix(".singular_values.png")
    singular_value_figure(bases, png, title)
    print(f"wrote {png}")


def _rom_build_galerkin(args, snap) -> int:
    if not (0.0 < args.tolerance < 1.0):
        raise InputError("--tolerance", f"allowed range is (0, 1), got {args.tolerance}")
    t0 = time.perf_counter()
    k = args.max_modes or 60
    rom = galerkin.reduce(snap, level=args.level, energy=1.0 - args.tolerance, max_modes=(k, max(k // 2, 1), 10))
    secs = time.perf_counter() - t0
    if args.ecsw > 0:
        pl, gl = galerkin.training_inputs(snap, args.ecsw_samples)
        rom = galerkin.train_ecsw(rom, pl, gl, tol=args.ecsw, unit=args.sampling,
                                  progress=lambda i, n: log.info("ECSW training run %d/%d", i, n))
    rom = dataclasses.replace(rom, meta=rom.meta | {"offline_seconds": time.perf_counter() - t0, "basis_seconds": secs})
    rom_modelfile.save_galerkin(rom, args.out)
    _singular_values_png(args.out, {f: (v["singular_values"], v["modes"]) for f, v in rom.meta["pod"].items()},
                         f"POD-Galerkin ROM of {rom.case} (first 60 singular values)")
    e = rom.meta.get("ecsw")
    print(f"POD-Galerkin ROM of {rom.case}: {rom.k} modes {rom.blocks} ({rom.n_supremizers} supremizers), "
          f"inf-sup {rom.meta['inf_sup']}, offline {rom.meta['offline_seconds']:.1f} s"
          + (f"; ECSW {e['zp_sampled']} + {e['op_sampled']} of {e['of']} {e['unit']}s "
             f"({e['zp_elements'] + e['op_elements']} of {e['of_elements']} elements evaluated)" if e else "")
          + (f"; {len(e['training_failed'])} ECSW training run(s) stopped early, their converged steps used"
             if e and e.get("training_failed") else ""))
    print(f"wrote {args.out}")
    return int(not np.isfinite(rom.V).all())


def add_parsers(sub) -> None:
    """The sub-commands of this group on ``sub``."""
    d = sub.add_parser("surrogate", help="neural surrogate of the force and volume curves: train, predict")
    ssub = d.add_subparsers(dest="surrogate_command", required=True)
    s = ssub.add_parser("train", help="train an MLP ensemble on a campaign's curves")
    s.add_argument("dataset", help="campaign.nc (its validation and test splits are the held-out ones)")
    s.add_argument("--add-train", dest="add_train", action="append", metavar="CAMPAIGN.nc",
                   help="also train on this campaign's samples (the same FOM question, training samples only, "
                        "e.g. from 'oomech dataset enrich'); repeatable")
    s.add_argument("--out", required=True, help="model file (.npz); learning curves beside it")
    s.add_argument("--members", type=int, default=5, help="ensemble members, [1, 100]")
    s.add_argument("--epochs", type=int, default=6000, help="maximum epochs (early stopping on validation)")
    s.add_argument("--hidden", default=None, help="hidden layer widths, e.g. 128,128,128 (default: 5 x 128)")
    s.add_argument("--lr", type=float, default=3e-3, help="initial learning rate")
    s.add_argument("--lr-final", dest="lr_final", type=float, default=None,
                   help="learning rate at the last epoch (exponential decay; default --lr / 100)")
    s.add_argument("--loss-power", dest="loss_power", type=float, default=2.0,
                   help="training loss: mean |error| ** this, [2, 16] (2: mean squared error; higher weighs "
                        "the largest errors more)")
    s.add_argument("--warp-knots", dest="warp_knots", type=int, default=0,
                   help="learned time warp of the ZP volume curves, pieces per protocol segment, [0, 64] (0: none)")
    s.add_argument("--warp-quantities", dest="warp_quantities", default=None,
                   help="comma-separated blocks to warp, by quantity (volume_zp: every protocol's) or "
                        "tag/quantity (default: the two relaxations' ZP volume)")
    s.add_argument("--residual-warp", dest="residual_warp", default=None,
                   help="comma-separated blocks to warp as a residual (quantity or tag/quantity, e.g. "
                        "compression_cyclic/volume_zp): the leading --smooth-modes POD modes stay on the fixed "
                        "grid and the warp reads the rest (these take precedence over --warp-quantities)")
    s.add_argument("--smooth-modes", dest="smooth_modes", type=int, default=None,
                   help="POD modes a residual warp keeps on the fixed grid, [1, 40] (default: TrainOptions', 8)")
    s.add_argument("--start", default=None, metavar="MODEL.npz",
                   help="continue from this model (trained on the same campaign and POD options) instead of "
                        "a random start; blocks it did not warp start at the identity warp")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--train-size", dest="train_size", type=int, default=None, help="use the first N training samples")
    s.add_argument("--metrics", default=None, help="also write the model's metadata and metrics as JSON")
    s.add_argument("--quiet", action="store_true")
    s.add_argument("--history", action="store_true",
                   help="train the recurrent history model on a history campaign ([[protocol]] kind = 'history'); "
                        "--hidden is then one width (default 64)")
    s.set_defaults(func=cmd_surrogate_train)
    s = ssub.add_parser("predict", help="curves for one parameter set, with ensemble spread")
    s.add_argument("model")
    s.add_argument("--set", action="append", metavar="NAME=VALUE", help="an input (SI; D and t_zp in um)")
    s.add_argument("--case", choices=["compression", "indentation"], default="compression")
    s.add_argument("--protocol", default=None, help="one protocol label (default: all, summary only); for a history "
                                                     "model a protocol file (time s, delta) or name")
    s.add_argument("--out-of-box", dest="out_of_box", choices=["refuse", "flag"], default="refuse")
    s.add_argument("--out", default=None, help="netCDF of the prediction (one case/protocol)")
    s.set_defaults(func=cmd_surrogate_predict)

    d = sub.add_parser("rom", help="POD reduced models: build")
    rsub = d.add_subparsers(dest="rom_command", required=True)
    s = rsub.add_parser("build", help="POD regression ROM from a campaign folder with field snapshots")
    s.add_argument("dataset", help="campaign folder (campaign.nc and fields_<case>_<protocol>.nc)")
    s.add_argument("--case", choices=["compression", "indentation"], default="compression")
    s.add_argument("--protocol", default="relaxation")
    s.add_argument("--tolerance", type=float, default=1e-8, help="POD energy left out, (0, 1)")
    s.add_argument("--max-modes", dest="max_modes", type=int, default=None)
    s.add_argument("--metrics", default=None, help="also write the held-out metrics as JSON")
    s.add_argument("--kind", choices=["regression", "galerkin"], default="regression",
                   help="non-intrusive POD regression, or the intrusive POD-Galerkin ROM")
    s.add_argument("--level", default=None, help="mesh level of the snapshots (galerkin; default: the campaign's)")
    s.add_argument("--ecsw", type=float, default=0.0, help="ECSW tolerance (galerkin; 0: no hyper-reduction)")
    s.add_argument("--ecsw-samples", dest="ecsw_samples", type=int, default=3,
                   help="training samples whose Galerkin runs train ECSW")
    s.add_argument("--sampling", choices=["element", "point"], default="element",
                   help="what ECSW samples: whole elements or single quadrature points (galerkin)")
    s.add_argument("--out", required=True, help="ROM file (.npz)")
    s.set_defaults(func=cmd_rom_build)
