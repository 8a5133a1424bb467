"""The ``oomech`` command line."""
from __future__ import annotations

import argparse
import contextlib
import logging
import sys
import time
from pathlib import Path

from oomech import schema
from oomech.errors import OomechError
from oomech.fom.mesh import LEVELS as MESH_LEVELS
from oomech.progress import Progress

log = logging.getLogger("oomech")

#: options that name a file or folder a command writes (checked before the command runs)
OUTPUT_OPTIONS = ("out", "record")
#: exit code of an operating-system I/O failure (a disk full, a file vanished)
IO_EXIT_CODE = 4


def _load_params(args):
    from oomech.fom.parameters import Parameters, parse_assignments

    overrides = parse_assignments(getattr(args, "set", None))
    if getattr(args, "params", None):
        return Parameters.from_toml(args.params, **overrides)
    return Parameters(overrides)


def cmd_strip(args) -> int:
    from oomech import __version__, io
    from oomech.errors import InputError
    from oomech.fom import zona
    from oomech.reports.strip import strip_dataset, strip_figure, strip_summary
    from oomech.fom.strip import strip_benchmark

    if not (1.0 < args.stretch <= 2.0):
        raise InputError("--stretch", f"allowed range is (1, 2], got {args.stretch}")
    params = _load_params(args)
    law = zona.from_params(params.solver())
    t0 = time.perf_counter()
    log.info("strip benchmark at stretch %.3f ...", args.stretch)
    res = strip_benchmark(law, {k: params[k] for k in ("theta_a", "theta_b", "gamma_1", "gamma_2")},
                          stretch=args.stretch)
    out = Path(args.out)
    summary = strip_summary(res)
    summary["wall_time_s"] = time.perf_counter() - t0
    io.write_netcdf(strip_dataset(res, params.as_dict(), __version__), out)
    io.write_json(summary, out.with_suffix(".json"))
    fig = strip_figure(res)
    io.save_figure(fig, out.with_suffix(".png"), dpi=120)
    print(f"theta_min = {res.theta_min_deg:.2f} deg (paper FE strip 62.29), J(theta_int) = {res.J_int:.3f}, "
          f"J(theta_ext) = {res.J_ext:.3f}, valley J = {res.valley_J:.3f}; wrote {out}, "
          f"{out.with_suffix('.json')}, {out.with_suffix('.png')}")
    return 0


def cmd_simulate(args) -> int:
    from oomech import io
    from oomech.fom import mesh as mesh_mod
    from oomech.fom import protocol as protocol_mod
    from oomech.fom.simulate import simulate, summary

    params = _load_params(args)
    geo = mesh_mod.Geometry(args.D, args.t_zp).check()
    prot = protocol_mod.named(args.protocol, geo.D)
    out = Path(args.out)
    with _solver_options(), Progress(f"simulate {args.case} {prot.name}", prot.duration, "s") as bar:
        ds = simulate(args.case, prot, params, mesh=args.mesh, fields=args.fields, geometry=geo,
                      penalty=args.penalty, progress=None if args.quiet else (lambda t, t_end, wall: bar.update(t)),
                      solver=_solver_table(args), max_wall=_max_wall(args.max_wall, "--max-wall"))
    io.write_netcdf(ds, out)
    s = summary(ds)
    print(f"{args.case} {prot.name}: {s.line()}; status {ds.attrs['status']}; wrote {out}")
    if ds.attrs["status"] != "ok":
        print(f"oomech: error: solver failed: {ds.attrs['reason']} (converged part kept in {out})", file=sys.stderr)
        return 3
    return 0


def cmd_fields(args) -> int:
    import numpy as np
    import xarray as xr

    from oomech import export, io
    from oomech.errors import InputError
    from oomech.fom import mesh as mesh_mod
    from oomech.fom import postprocess, spaces
    from oomech.reports.fields import j_figure

    path = Path(args.run)
    if not path.is_file():
        raise InputError("run", f"file not found: {path}")
    with xr.open_dataset(path) as ds:
        ds = ds.load()
    if "u_r" not in ds:
        raise InputError("run", f"{path} has no field snapshots; rerun 'oomech simulate' with --fields")
    a = ds.attrs
    cm = mesh_mod.build(a["case"], mesh_mod.Geometry(float(a["D_um"]), float(a["t_zp_um"])), a["mesh_level"])
    S = spaces.build_spaces(cm)
    if S.n_nodes != ds.sizes["node"]:
        raise InputError("run", "mesh of the run does not match the rebuilt mesh (different oomech version?)")
    from skfem import Basis, ElementTriP2
    cells = Basis(cm.skfem(), ElementTriP2(), intorder=1).element_dofs.T
    snaps, xs = [], []
    for k in range(ds.sizes["step_time"]):
        x = np.zeros(S.n_dofs)
        x[0:S.n_u:2] = ds.u_r.values[k]
        x[1:S.n_u:2] = ds.u_z.values[k]
        x[S.mu_offset:S.p_offset] = ds.mu.values[k]
        x[S.p_offset:] = ds.p.values[k]
        xs.append(x)
        u = np.column_stack([ds.u_r.values[k], ds.u_z.values[k], np.zeros(S.n_nodes)])
        mu = np.nan_to_num(postprocess.nodal_mu(S, x))
        snaps.append(({"displacement": u, "mu": mu},
                      {"J": postprocess.element_J(S, x), "zona": np.isin(np.arange(cm.t.shape[1]), cm.zp).astype(float)}))
    out = Path(args.out)
    pvd, xdmf = export.write_series(out, S.node_xy.T, cells, snaps, ds.step_time.values)
    t_plot = float(a["protocol_times"][1]) if args.time is None else args.time
    k = int(np.argmin(np.abs(ds.step_time.values - t_plot)))
    u = np.column_stack([ds.u_r.values[k], ds.u_z.values[k]])[: cm.n_vertices]
    fig = j_figure(cm.p.T, cm.t.T, u, postprocess.element_J(S, xs[k]),
                   f"{a['case']}, t = {ds.step_time.values[k]:.1f} s, delta = {float(ds.delta_step[k]):.2f}")
    png = out / "J.png"
    io.save_figure(fig, png, dpi=130)
    from oomech.fom.parameters import Parameters
    params = Parameters(schema.params_of(ds))
    sl = postprocess.scan_line(S, params, xs[k])
    ref_out, def_out = postprocess.nucleus_outline(S, xs[k])
    derived = xr.Dataset(
        {"theta_ref": ("scan_point", sl.theta_ref, {"units": "deg", "long_name": "reference fibre inclination"}),
         "theta_def": ("scan_point", sl.theta_def, {"units": "deg", "long_name": "deformed mean fibre angle to e_R"}),
         "nucleus_ref": (("coord", "outline_point"), ref_out, {"units": "um", "long_name": "nucleus sector outline, reference"}),
         "nucleus_def": (("coord", "outline_point"), def_out, {"units": "um", "long_name": "nucleus sector outline, deformed"})},
        coords={"t_hat": ("scan_point", sl.t_hat, {"units": "1", "long_name": "normalised ZP thickness coordinate"}),
                "coord": ("coord", np.array(["r", "z"]), {"units": "1", "long_name": "component"})},
        attrs={"time_s": float(ds.step_time.values[k]), "scan_line": "equator, perpendicular to the load"})
    io.write_netcdf(derived, out / "derived.nc")
    print(f"wrote {pvd}, {xdmf} ({len(snaps)} snapshots), {png} and {out / 'derived.nc'} "
          f"(theta_def scan line, nucleus outline)")
    return 0


def cmd_verify(args) -> int:
    from oomech import io
    from oomech.fom.verification import run_suite
    from oomech.reports.verification import markdown

    t0 = time.perf_counter()
    result = run_suite(quick=args.quick, progress=lambda msg: log.info("verify: %s (%.0f s)", msg, time.perf_counter() - t0))
    result["wall_time_s"] = time.perf_counter() - t0
    out = Path(args.out)
    io.write_json(result, out / "verification.json")
    with io.atomic_path(out / "verification.md") as tmp:
        tmp.write_text(markdown(result))
    failed = [c["name"] for c in result["checks"] if not c["passed"]]
    print(f"verification {'passed' if not failed else 'FAILED: ' + ', '.join(failed)}; "
          f"{len(result['checks'])} checks in {result['wall_time_s']:.0f} s; wrote {out}/verification.md")
    return 0 if not failed else 1


def cmd_dataset_generate(args) -> int:
    from oomech.datasets import campaign, spec as spec_mod, store

    spec = spec_mod.load(args.spec)
    if args.workers is not None and not 1 <= args.workers <= 256:
        from oomech.errors import InputError
        raise InputError("--workers", f"allowed range is [1, 256], got {args.workers}")

    with Progress(f"campaign {spec.name}", None, "runs") as bar:
        def progress(done, total, elapsed, eta, res):
            bar.update(done, f"last {res['key']}: {res['status']}", total=total)

        path = campaign.generate(spec, args.out, scheduler=args.scheduler, workers=args.workers,
                                 progress=None if args.quiet else progress,
                                 task_time_limit=_max_wall(args.task_time_limit, "--task-time-limit"))
    ds = store.open_campaign(path)
    print(store.info(ds))
    print(f"wrote {path}")
    return 0


def cmd_dataset_info(args) -> int:
    from oomech.datasets import store

    ds = store.open_campaign(args.file)
    print(store.info(ds))
    return 0


def cmd_dataset_enrich(args) -> int:
    import numpy as np

    from oomech import io
    from oomech.datasets import enrich, sampling, spec as specmod, store
    from oomech.errors import InputError
    from oomech.surrogate import acquisition, curves, modelfile

    base = specmod.load(args.spec)
    model = modelfile.load(args.surrogate)
    names = tuple(r.name for r in base.vary)
    if tuple(model.box.names) != names or not (
            np.allclose(model.box.low, [r.low for r in base.vary], rtol=1e-12, atol=0)
            and np.allclose(model.box.high, [r.high for r in base.vary], rtol=1e-12, atol=0)):
        raise InputError("--surrogate", f"its box ({', '.join(model.box.names)}) is not the spec's [vary] box")
    if model.meta.get("dataset_hash") != base.hash:
        log.warning("the surrogate learned campaign %s, the spec is %s (same box: scoring anyway)",
                    model.meta.get("dataset_hash"), base.hash)
    if not (np.isfinite(args.power) and 0.0 < args.power <= 10.0):
        raise InputError("--power", f"allowed range is (0, 10], got {args.power}")
    X = enrich.candidates(base, args.candidates, args.seed)
    have = sampling.design(base)
    existing = enrich.to_unit(base, np.stack([have[n] for n in names], axis=1)) if names else None
    U = enrich.to_unit(base, X)
    if args.acquisition == "spread":
        score = acquisition.spread_score(model, X, args.quantity)
        sel = enrich.select(U, score, args.samples, args.min_distance, existing)
        what = f"spread of {args.quantity}"
    else:
        if args.campaign is None:
            raise InputError("--campaign", "the error acquisition needs the base campaign's curves (campaign.nc)")
        cs = curves.from_campaign(store.open_campaign(args.campaign))
        if cs.spec_hash != model.meta.get("dataset_hash"):
            raise InputError("--campaign", f"is campaign {cs.spec_hash}, the surrogate learned {model.meta.get('dataset_hash')}")
        em = acquisition.fit_error_model(model, cs, args.quantity, seed=args.seed)
        score = em(X)
        sel = enrich.thin(U, score ** args.power, args.samples, args.min_distance, existing, seed=args.seed)
        sel = enrich.Selection(sel.index, score[sel.index], sel.skipped_close)
        what = f"predicted {args.quantity} error (fitted to {em.errors.size} training samples, density ~ error^{args.power:g})"
    if sel.index.size < args.samples:
        log.warning("only %d of %d samples keep --min-distance %g: pass a smaller distance or more candidates",
                    sel.index.size, args.samples, args.min_distance)
    new = enrich.enriched_spec(base, X[sel.index], args.name)
    io.write_text(specmod.dumps(new), args.out)
    print(f"picked {sel.index.size} of {args.candidates} candidates ({what} "
          f"{sel.score.max():.4g} .. {sel.score.min():.4g}; candidates' median {np.median(score):.4g}; "
          f"{sel.skipped_close} passed over as too close); wrote {args.out}")
    return 0


def cmd_dataset_compare(args) -> int:
    from oomech import io
    from oomech.datasets import compare, store

    cmp = compare.compare(store.open_campaign(args.a), store.open_campaign(args.b))
    res = compare.summary(cmp)
    for tag, r in res.items():
        print(f"{tag}: {r['samples']} samples; force max |dF|/peak median {100 * r['force_error_max_median']:.2f} % "
              f"max {100 * r['force_error_max_max']:.2f} %; RMS median {r['force_error_rms_median']:.3g} uN; "
              f"ZP volume max |dV| median {r['volume_zp_error_max_median']:.3g} pp max {r['volume_zp_error_max_max']:.3g} pp")
    if args.out:
        io.write_json({"a": str(args.a), "b": str(args.b)} | cmp.attrs | {"summary": res}, args.out)
        print(f"wrote {args.out}")
    return 0


def _solver_table(args) -> dict:
    """The solver table of the --substeps / --force-tol / --volume-tol options."""
    return {k: v for k, v in (("viscous_substeps", args.substeps), ("viscous_scheme", args.fibre_scheme),
                              ("time_scheme", getattr(args, "time_scheme", None)),
                              ("force_tol", args.force_tol), ("volume_tol", args.volume_tol)) if v is not None}


@contextlib.contextmanager
def _solver_options():
    """An invalid solver-table entry is reported under its option's name."""
    from oomech.errors import InputError
    try:
        yield
    except InputError as exc:
        if exc.field.startswith("solver."):
            opt = {"viscous_substeps": "--substeps", "viscous_scheme": "--fibre-scheme"}.get(
                exc.field[7:], "--" + exc.field[7:].replace("_", "-"))
            raise InputError(opt, exc.message) from None
        raise


def _add_solver_options(s):
    s.add_argument("--substeps", type=int, default=None,
                   help="sub-steps of the fibre update per time step (default 1; 8 for accurate holds)")
    s.add_argument("--fibre-scheme", dest="fibre_scheme", choices=("lagged", "implicit"), default=None,
                   help="fibre update: the stretch-ratio factor X at the start (lagged, the default) or the end "
                        "(implicit, backward Euler in 1/X) of each sub-step")
    s.add_argument("--time-scheme", dest="time_scheme", choices=("backward_euler", "bdf2"), default=None,
                   help="time integration: backward Euler (first order, the default) or variable-step BDF2 (second "
                        "order; with --fibre-scheme implicit and one sub-step)")
    s.add_argument("--force-tol", dest="force_tol", type=float, default=None,
                   help="local-error step control: largest local error of the force per step, uN (default off)")
    s.add_argument("--volume-tol", dest="volume_tol", type=float, default=None,
                   help="local-error step control: largest local error of the volumes per step, V/V0 (default off)")


def cmd_import(args) -> int:
    import numpy as np

    from oomech import io
    from oomech.datasets import measurements

    t0 = args.t0
    if t0 != "auto":
        try:
            t0 = float(t0)
        except ValueError:
            from oomech.errors import InputError
            raise InputError("--t0", f"must be 'auto' or a time in s, got {args.t0!r}") from None
    meas = measurements.import_csv(args.force, args.specimens, args.volumes, case=args.case, protocol=args.protocol,
                                   t0=t0, baseline=not args.keep_baseline, rate_hz=args.rate, pixel_um=args.pixel)
    io.write_netcdf(meas, args.out)
    labels = meas.attrs["specimen_labels"].split(", ")
    for k, lab in enumerate(labels):
        print(f"  {lab}: start {float(meas.trigger_time[k]):.3f} s on the file's clock, baseline "
              f"{float(meas.force_baseline[k]):+.3g} uN, noise {float(meas.force_noise_sd[k]):.2g} uN, "
              f"{int(np.isfinite(meas.image_time.values[k]).sum())} images")
    print(f"{len(labels)} specimens ({args.case}, {args.protocol}), {meas.sizes['time']} samples at "
          f"{meas.attrs['sampling_hz']:g} Hz over 0-{float(meas.time[-1]):.1f} s; wrote {args.out}")
    return 0


def cmd_params(args) -> int:
    from oomech.fom.parameters import SPECS

    rows = [(s.name, f"{s.default:g}", s.unit, s.range_text(), s.description) for s in SPECS.values()]
    from oomech.datasets.spec import GEOMETRY
    from oomech.fom.mesh import Geometry
    g = Geometry()
    rows += [(n, f"{getattr(g, n):g}", "um", f"[{GEOMETRY[n][0]:g}, {GEOMETRY[n][1]:g}] um", d) for n, d in
             (("D", "outer diameter (geometry; simulate --D)"), ("t_zp", "zona thickness (geometry; simulate --t-zp)"))]
    if args.name:
        rows = [r for r in rows if r[0] in args.name]
        unknown = sorted(set(args.name) - {r[0] for r in rows})
        if unknown:
            from oomech.errors import InputError
            raise InputError("name", f"unknown parameter {unknown[0]!r}; 'oomech params' lists them")
    w = [max(len(r[i]) for r in rows + [("name", "default", "unit", "allowed", "")]) for i in range(4)]
    print("  ".join(h.ljust(w[i]) for i, h in enumerate(("name", "default", "unit", "allowed"))) + "  description")
    for r in rows:
        print("  ".join(r[i].ljust(w[i]) for i in range(4)) + "  " + r[4])
    print("SI units; set with --set NAME=VALUE or a --params TOML file.")
    return 0


def _max_wall(value, flag):
    """A wall-time budget option (s; 0: no limit) as simulate()'s ``max_wall``."""
    import math

    if value is None:
        return None
    if not (math.isfinite(value) and value >= 0):
        from oomech.errors import InputError
        raise InputError(flag, f"allowed range is [0, inf) s (0: no limit), got {value!r}")
    return None if value == 0 else float(value)


def cmd_synth(args) -> int:
    from oomech import io
    from oomech.datasets import synth

    if not 1 <= args.n <= 1000:
        from oomech.errors import InputError
        raise InputError("--n", f"allowed range is [1, 1000], got {args.n}")
    if not 0.05 <= args.pixel <= 10.0:
        from oomech.errors import InputError
        raise InputError("--pixel", f"allowed range is [0.05, 10] um, got {args.pixel}")
    params = _load_params(args)
    from oomech.fom.parameters import parse_assignments
    hidden = parse_assignments(args.hidden)
    if hidden:
        params.replace(**hidden)                      # validates names and ranges now
    spec = synth.SynthSpec(n_specimens=args.n, case=args.case, protocol=args.protocol, pixel_um=args.pixel,
                           mesh=args.mesh, seed=args.seed, force_noise_uN=args.noise,
                           solver=tuple(_solver_table(args).items()))
    with _solver_options():
        meas, record = synth.generate(spec, truth=params, extra_effect=(lambda p: p.replace(**hidden)) if hidden else None,
                                      progress=lambda i, n: log.info("virtual oocyte %d/%d done", i, n))
    if hidden:
        record["hidden_effect"] = {k: float(v) for k, v in hidden.items()}
    io.write_netcdf(meas, args.out)
    if args.record:
        io.write_json(record, args.record)
    print(f"{args.n} virtual oocytes ({args.case}, {args.protocol}); wrote {args.out}"
          + (f" and the generator record {args.record}" if args.record else ""))
    return 0


def epoch_progress(bar=None):
    """The training's progress(epoch, total, train loss, validation loss) on ``bar`` (a
    Progress; default plain log lines)."""
    bar = Progress("surrogate train", None, "epochs", terminal=False) if bar is None else bar

    def progress(epoch, total, train_loss, val_loss):
        bar.update(epoch, f"train {train_loss:.3e}, validation {val_loss:.3e} (ETA at most: early stopping)",
                   total=total)
    return progress


def cmd_surrogate_train(args) -> int:
    import json

    import numpy as np

    from oomech import io
    from oomech.datasets import store
    from oomech.errors import InputError
    from oomech.reports import learning
    from oomech.surrogate import curves, modelfile, network, train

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
    tr = __import__("dataclasses").replace(tr, model=__import__("dataclasses").replace(
        tr.model, meta=tr.model.meta | shas))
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


def cmd_surrogate_predict(args) -> int:
    import numpy as np

    from oomech import io
    from oomech.errors import InputError
    from oomech.surrogate import modelfile

    model = modelfile.load(args.model).with_out_of_box(args.out_of_box)
    values = _float_assignments(args.set, "--set")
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


def _float_assignments(items, option):
    """NAME=VALUE strings to floats (names checked by the model that takes them)."""
    from oomech.errors import InputError
    out = {}
    for item in items or []:
        if "=" not in item:
            raise InputError(option, f"expected NAME=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise InputError(k.strip(), f"must be a number, got {v!r}") from None
    return out


def cmd_calibrate(args) -> int:
    import json

    from oomech import io
    from oomech.calibration import objective, targets, validation, workflow
    from oomech.errors import InputError
    from oomech.reports import calibration as report
    from oomech.surrogate import modelfile

    if args.model not in ("surrogate", "fom"):
        raise InputError("--model", f"must be 'surrogate' (search on a surrogate, the FOM verifies) or 'fom' (the "
                                    f"FOM in the loop), got {args.model!r}")
    if args.model == "fom" or not args.surrogate:
        return _calibrate_fom(args, "--model fom" if args.model == "fom" else "no --surrogate given")
    sur = modelfile.load(args.surrogate)
    tg = [targets.load(p) for p in args.data]
    val = [targets.load(p) for p in (args.validate or [])]
    quantities = tuple(q.strip() for q in args.quantities.split(","))
    for q in quantities:
        if q not in ("force", "volume_zp", "volume_op"):
            raise InputError("--quantities", f"entries must be force, volume_zp or volume_op; got {q!r}")
    free = tuple(f.strip() for f in args.free.split(",")) if args.free else None

    def progress(n, tag):
        log.info("FOM run %d (%s) done", n, tag)
    if args.per_specimen:
        return _calibrate_specimens(args, sur, free, quantities, progress)
    res = workflow.run(sur, tg, free=free, held=_float_assignments(args.hold, "--hold"), objective=objective.Objective(quantities=quantities),
                       verify=args.verify, mesh=args.mesh, seed=args.seed, polish=args.polish,
                       mesh_error=args.mesh_error, progress=progress)
    table = report.write(res, args.out)
    if val:
        u = res.verification.u if res.verification is not None else res.fit.u
        pv = validation.predict_protocols(res.space, u, val, mesh=args.mesh, surrogate=sur)
        io.write_json({k: {kk: vv for kk, vv in v.items() if not kk.endswith("pred")} for k, v in pv.items()},
                      Path(args.out) / "validation.json")
    print(report.markdown(table))
    if val:
        print("validation predictions (FOM at the calibrated parameters):")
        for k, v in pv.items():
            print(f"  {k}: " + json.dumps({kk: round(x, 4) for kk, x in v["fom"].items()}))
    print(f"wrote {args.out}/parameters.toml, calibration.nc, verification.md/.json, fit.png")
    return 0


def _calibrate_fom(args, why) -> int:
    from oomech.calibration import fom_fit, objective, targets
    from oomech.errors import InputError
    from oomech.reports import fom_calibration as report

    if args.per_specimen or args.validate or args.polish or args.mesh_error:
        raise InputError("--model", "the FOM route fits the mean curves only (no --per-specimen, --validate, "
                                    "--polish or --mesh-error yet)")
    tg = [targets.load(p) for p in args.data]
    quantities = tuple(q.strip() for q in args.quantities.split(","))
    free = tuple(f.strip() for f in args.free.split(",")) if args.free else ("c0", "k_ref")
    held = _float_assignments(args.hold, "--hold")
    log.info("calibration route: the FOM in the loop (%s); %d target(s), free %s", why, len(tg), ", ".join(free))
    res = fom_fit.calibrate(tg, free=free, held=held, objective=objective.Objective(quantities=quantities),
                            mesh=args.mesh, progress=lambda n, tag: log.info("FOM run %d (%s)", n, tag))
    s = report.write(res, args.out, why)
    for e in res.estimates:
        print(f"  {e.name} = {e.value:.4g}  95 % [{e.interval[0]:.4g}, {e.interval[1]:.4g}]  {e.status}")
    print(f"route: {s['route']} ({why}); {res.fom_runs} FOM runs, {res.seconds:.0f} s; wrote {args.out}/"
          f"parameters.toml, calibration.json, fit.png")
    return 0


def _calibrate_specimens(args, sur, free, quantities, progress) -> int:
    """``calibrate --per-specimen``: every specimen of one measurement file at its own
    geometry, then the population (calibration.population)."""
    from oomech import io
    from oomech.calibration import objective, population, targets
    from oomech.errors import InputError
    from oomech.reports import calibration as report

    if len(args.data) != 1 or args.validate:
        raise InputError("--per-specimen", "takes exactly one measurement file and no --validate")
    tg = targets.load_specimens(args.data[0])
    pop = population.calibrate_specimens(sur, tg, free=free, held=_float_assignments(args.hold, "--hold"),
                                         objective=objective.Objective(quantities=quantities), verify=args.verify,
                                         mesh=args.mesh, seed=args.seed, polish=args.polish,
                                         mesh_error=args.mesh_error, progress=progress,
                                         on_specimen=lambda k, n: log.info("specimens done: %d/%d", k, n))
    out = Path(args.out)
    for k, r in zip(pop.indices, pop.specimens):
        report.write(r, out / f"specimen_{k:02d}")
    tab = population.table(pop)
    io.write_json(tab, out / "population.json")
    print(f"{tab['n_specimens']} specimens calibrated, {len(pop.skipped)} skipped")
    for k, r in pop.skipped:
        print(f"  skipped specimen {k}: {r}")
    print("| parameter | centre | 95 % interval of the centre | between-specimen sd | within (fit) sd | identifiable in |")
    print("|---|---|---|---|---|---|")
    for e in pop.estimates:
        lo, hi = e.interval95
        print(f"| {e.name} | {e.centre:.4g} | [{lo:.4g}, {hi:.4g}] | {e.sd_between:.3g} | {e.sd_within:.3g} | "
              f"{e.n_identifiable}/{len(e.values)} |")
    print("(sd of ln(value) for log-scale parameters)")
    print(f"wrote {out}/population.json and specimen_NN/ (parameters.toml, verification.md/.json, fit.png)")
    return 0


def cmd_screen(args) -> int:
    from oomech import io
    from oomech.calibration import screening
    from oomech.reports import calibration as report
    from oomech.surrogate import modelfile

    sur = modelfile.load(args.model)
    ds = screening.screen(sur, args.method, n=args.n, seed=args.seed, case=args.case)
    out = Path(args.out)
    io.write_netcdf(ds, out / f"screening_{args.method}.nc")
    report.screening_figure(ds, out / f"screening_{args.method}.png")
    rank = screening.ranking(ds)
    io.write_json({"ranking": rank, "influential": screening.influential(ds), "method": args.method,
                   "samples": ds.attrs["samples"]}, out / f"screening_{args.method}.json")
    for o, ps in rank.items():
        print(f"{o}: {', '.join(ps) if ps else '(none above 5 %)'}")
    print(f"{ds.attrs['samples']} surrogate evaluations; wrote {out}/screening_{args.method}.nc/.png/.json")
    return 0


def cmd_pipeline(args) -> int:
    from oomech import pipeline

    path, state = pipeline.run(args.preset, args.out, stage=args.stage, workers=args.workers)
    m = __import__("oomech.reports.html", fromlist=["metrics"]).metrics(state)
    for k, v in m.items():
        if v is not None and not k.startswith("validation."):
            print(f"  {k}: {v:.4g}" if isinstance(v, float) else f"  {k}: {v}")
    print(f"pipeline ({args.preset}) done in {state['total_seconds']:.0f} s; report: {path}")
    return 0


def cmd_report(args) -> int:
    import json

    from oomech.errors import InputError
    from oomech.reports import html

    d = Path(args.dir)
    if not (d / "pipeline.json").is_file():
        raise InputError("dir", f"{d} holds no pipeline.json (run 'oomech pipeline --out {d}' first)")
    state = json.loads((d / "pipeline.json").read_text())
    path = html.write_report(d, state)
    print(f"wrote {path} and {d / 'report.json'}")
    return 0


def cmd_rom_build(args) -> int:
    import json

    from oomech import io
    from oomech.rom import modelfile, regression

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
    model = __import__("dataclasses").replace(model, meta=model.meta | {"metrics": res})
    modelfile.save(model, args.out)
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
    from pathlib import Path

    from oomech.reports.pod import singular_value_figure
    png = Path(out).with_suffix(".singular_values.png")
    singular_value_figure(bases, png, title)
    print(f"wrote {png}")


def _rom_build_galerkin(args, snap) -> int:
    import numpy as np

    from oomech.errors import InputError
    from oomech.fom import mesh as mesh_mod
    from oomech.rom import galerkin, modelfile

    if not (0.0 < args.tolerance < 1.0):
        raise InputError("--tolerance", f"allowed range is (0, 1), got {args.tolerance}")
    t0 = time.perf_counter()
    k = args.max_modes or 60
    rom = galerkin.reduce(snap, level=args.level, energy=1.0 - args.tolerance, max_modes=(k, max(k // 2, 1), 10))
    secs = time.perf_counter() - t0
    if args.ecsw > 0:
        tr = snap.where("train")
        names = list(snap.box.names)
        pl, gl = [], []
        for x in tr.X[: args.ecsw_samples]:
            p = dict(zip(names, x))
            g0 = mesh_mod.Geometry()
            gl.append(mesh_mod.Geometry(D=p.pop("D", g0.D), t_zp=p.pop("t_zp", g0.t_zp)))
            pl.append(p)
        rom = galerkin.train_ecsw(rom, pl, gl, tol=args.ecsw, unit=args.sampling,
                                  progress=lambda i, n: log.info("ECSW training run %d/%d", i, n))
    rom = __import__("dataclasses").replace(rom, meta=rom.meta | {"offline_seconds": time.perf_counter() - t0,
                                                                  "basis_seconds": secs})
    modelfile.save_galerkin(rom, args.out)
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


def cmd_discrepancy(args) -> int:
    from oomech.calibration import targets
    from oomech.discrepancy import workflow
    from oomech.errors import InputError
    from oomech.reports import discrepancy as report

    tg = [targets.load(p) for p in args.data]
    if len({t.tag for t in tg}) != len(tg):
        raise InputError("data", "one measurement file per (case, protocol)")
    if len(tg) < 2:
        raise InputError("data", "needs at least two protocols (one to calibrate, others to compare)")
    sur = None
    if args.surrogate:
        from oomech.surrogate import modelfile
        sur = modelfile.load(args.surrogate)
    free = tuple(f.strip() for f in args.free.split(","))
    settings = workflow.Settings(free=free, mesh=args.mesh, calibration=args.calibration)
    res = workflow.run(tg, settings, surrogate=sur, progress=lambda n, tag: log.info("FOM run %d (%s)", n, tag))
    f = report.write(res, args.out)
    print(report.markdown(f))
    print(f"{res.fom_runs} FOM runs, {res.seconds:.0f} s; wrote {args.out}/discrepancy.json, .md and gap.png")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from oomech import __version__

    p = argparse.ArgumentParser(prog="oomech", description=__doc__)
    p.add_argument("--version", action="version", version=f"oomech {__version__}")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("strip", help="equibiaxial ZP strip benchmark (Sec. 5.4), drained long-term limit")
    s.add_argument("--stretch", type=float, default=1.2, help="in-plane stretch lambda, in (1, 2]")
    s.add_argument("--params", help="TOML file of parameters (SI units)")
    s.add_argument("--set", action="append", metavar="NAME=VALUE", help="override one parameter (SI)")
    s.add_argument("--out", default="out/strip.nc", help="netCDF output; .json and .png beside it")
    s.set_defaults(func=cmd_strip)

    s = sub.add_parser("simulate", help="full-order FE model of a compression or indentation test")
    s.add_argument("--case", choices=["compression", "indentation"], default="compression")
    s.add_argument("--protocol", default="relaxation",
                   help="relaxation, cyclic, or a file of (time s, delta) breakpoints")
    s.add_argument("--params", help="TOML file of parameters (SI units)")
    s.add_argument("--set", action="append", metavar="NAME=VALUE", help="override one parameter (SI)")
    s.add_argument("--mesh", choices=list(MESH_LEVELS), default="default")
    s.add_argument("--D", type=float, default=142.71, help="outer diameter, um")
    s.add_argument("--t-zp", dest="t_zp", type=float, default=14.43, help="zona thickness, um")
    s.add_argument("--penalty", type=float, default=1.0, help="contact penalty, MPa/um")
    s.add_argument("--fields", action="store_true", help="store field snapshots (u, mu, p)")
    _add_solver_options(s)
    s.add_argument("--max-wall", dest="max_wall", type=float, default=3600.0,
                   help="wall-time budget of the run, s (0: no limit); a run over it stops as failed with what "
                        "converged (default 3600)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--out", default="out/run.nc", help="netCDF output")
    s.set_defaults(func=cmd_simulate)

    s = sub.add_parser("params", help="the model's parameters: defaults (Table 1), units, allowed ranges")
    s.add_argument("name", nargs="*", help="only these parameters")
    s.set_defaults(func=cmd_params)

    s = sub.add_parser("import", help="a lab's CSV exports (force, specimens, volumes) as a measurement file")
    s.add_argument("force", help="CSV: specimen, time_<s|ms|min>, force_<uN|mN|nN|N> (other columns ignored)")
    s.add_argument("--specimens", required=True, help="CSV: specimen, D_um, t_zp_um [, t0_s: start of the loading]")
    s.add_argument("--volumes", default=None, help="CSV: specimen, time_<unit>, volume_zp [, volume_op] (V/V0)")
    s.add_argument("--case", choices=["compression", "indentation"], required=True)
    s.add_argument("--protocol", default="relaxation", help="relaxation, cyclic, or a file of (time s, delta) breakpoints")
    s.add_argument("--t0", default="auto",
                   help="start of the loading on the files' clock, s, for every specimen; auto: detected from each "
                        "force record unless the specimens file gives t0_s (default auto)")
    s.add_argument("--keep-baseline", dest="keep_baseline", action="store_true",
                   help="keep the force offset before the start (default: subtracted)")
    s.add_argument("--rate", type=float, default=10.0, help="output sampling rate, Hz (default 10)")
    s.add_argument("--pixel", type=float, default=None, help="pixel size of the images the volumes come from, um")
    s.add_argument("--out", required=True, help="measurement netCDF (the schema of 'oomech synth')")
    s.set_defaults(func=cmd_import)

    s = sub.add_parser("fields", help="export field snapshots of a run (--fields) to VTU/XDMF and plot J")
    s.add_argument("run", help="netCDF written by 'oomech simulate --fields'")
    s.add_argument("--out", default="out/fields", help="output folder")
    s.add_argument("--time", type=float, default=None, help="time of the J plot, s (default: end of ramp)")
    s.set_defaults(func=cmd_fields)

    s = sub.add_parser("verify", help="FOM verification suite; writes verification.json and .md")
    s.add_argument("--quick", action="store_true", help="coarse meshes and small studies")
    s.add_argument("--out", default="out/verify", help="output folder")
    s.set_defaults(func=cmd_verify)

    d = sub.add_parser("dataset", help="FOM campaigns: generate, info")
    dsub = d.add_subparsers(dest="dataset_command", required=True)
    s = dsub.add_parser("generate", help="run a campaign spec (TOML) on Dask; resumable")
    s.add_argument("spec", help="campaign TOML")
    s.add_argument("--out", required=True, help="campaign folder (parts/, spec.json, campaign.nc)")
    s.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    s.add_argument("--workers", type=int, default=None, help="worker processes of the embedded LocalCluster")
    s.add_argument("--task-time-limit", dest="task_time_limit", type=float, default=3600.0,
                   help="wall-time budget of each sample's run, s (0: no limit); a sample over it is recorded as "
                        "failed and the campaign goes on (default 3600)")
    s.add_argument("--quiet", action="store_true")
    s.set_defaults(func=cmd_dataset_generate)
    s = dsub.add_parser("enrich", help="a campaign spec of new samples where a surrogate's ensemble spread or "
                                        "predicted error is largest")
    s.add_argument("spec", help="the base campaign's TOML (its box, FOM question and design)")
    s.add_argument("--surrogate", required=True, help="model file trained on the base campaign")
    s.add_argument("--samples", type=int, required=True, help="new samples to pick, [1, candidates]")
    s.add_argument("--out", required=True, help="TOML of the enrichment campaign (listed design, all training)")
    s.add_argument("--candidates", type=int, default=8192, help="Sobol candidates scored, [1, 1e7]")
    s.add_argument("--min-distance", dest="min_distance", type=float, default=0.2,
                   help="least distance between picks and from the base samples, unit cube of the sampling "
                        "coordinates, >= 0")
    s.add_argument("--acquisition", choices=("spread", "error"), default="spread",
                   help="spread: greedy by the ensemble's spread; error: a density following the surrogate's "
                        "error predicted from its training samples' errors (needs --campaign)")
    s.add_argument("--campaign", default=None, help="the base campaign.nc the surrogate learned (for --acquisition error)")
    s.add_argument("--power", type=float, default=2.0,
                   help="--acquisition error: candidates kept with probability (error / largest)^power, (0, 10]")
    s.add_argument("--quantity", default="volume_zp", help="output quantity whose spread or error is the score")
    s.add_argument("--seed", type=int, default=1, help="seed of the candidate set")
    s.add_argument("--name", default=None, help="campaign name (default: the base name + '-enriched')")
    s.set_defaults(func=cmd_dataset_enrich)
    s = dsub.add_parser("compare", help="curve differences of two campaigns of the same samples")
    s.add_argument("a", help="campaign.nc")
    s.add_argument("b", help="campaign.nc of the same design (the reference of the differences)")
    s.add_argument("--out", default=None, help="JSON of the summary")
    s.set_defaults(func=cmd_dataset_compare)
    s = dsub.add_parser("info", help="summarise a campaign file")
    s.add_argument("file")
    s.set_defaults(func=cmd_dataset_info)

    s = sub.add_parser("synth", help="synthetic experiment: virtual oocytes measured like the paper's")
    s.add_argument("--n", type=int, default=7, help="number of specimens")
    s.add_argument("--case", choices=["compression", "indentation"], default="compression")
    s.add_argument("--protocol", default="relaxation", help="relaxation, cyclic or a (time, delta) file")
    s.add_argument("--params", help="TOML of the truth parameters (SI)")
    s.add_argument("--set", action="append", metavar="NAME=VALUE")
    s.add_argument("--pixel", type=float, default=0.5, help="image pixel size, um")
    s.add_argument("--noise", type=float, default=0.2, help="force sensor noise sd, uN")
    s.add_argument("--mesh", choices=list(MESH_LEVELS), default="coarse")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--out", default="out/synth.nc")
    s.add_argument("--record", default=None, help="JSON for the generator record (truth); kept out of --out")
    s.add_argument("--hidden", action="append", metavar="NAME=VALUE",
                   help="switch on an extra physical effect (e.g. op_visc_modulus=500, damage_max=0.3, mu_f=0.3, "
                        "k_ratio=3); recorded only in --record, never in the output")
    _add_solver_options(s)
    s.set_defaults(func=cmd_synth)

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
    s.set_defaults(func=cmd_surrogate_train)
    s = ssub.add_parser("predict", help="curves for one parameter set, with ensemble spread")
    s.add_argument("model")
    s.add_argument("--set", action="append", metavar="NAME=VALUE", help="an input (SI; D and t_zp in um)")
    s.add_argument("--case", choices=["compression", "indentation"], default="compression")
    s.add_argument("--protocol", default=None, help="one protocol label (default: all, summary only)")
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

    s = sub.add_parser("calibrate", help="calibrate against measured data: surrogate search, FOM verification")
    s.add_argument("data", nargs="+", help="measurement netCDF(s) (oomech synth or the CSV import) to fit")
    s.add_argument("--model", choices=["surrogate", "fom"], default="surrogate",
                   help="surrogate: search on --surrogate, the FOM verifies; fom: least squares with the FOM in the "
                        "loop (any protocol; taken when no --surrogate is given)")
    s.add_argument("--surrogate", required=False, help="surrogate model file")
    s.add_argument("--verify", choices=["fom", "none"], default="fom")
    s.add_argument("--mesh", choices=list(MESH_LEVELS), default="coarse", help="FOM mesh of the verification")
    s.add_argument("--mesh-error", action="store_true",
                   help="add the verifying FOM's mesh-discretisation error to the uncertainty (the FOM at the "
                        "estimate on the next finer mesh too, about 4-5 times a run on --mesh; not with --mesh fine)")
    s.add_argument("--polish", type=int, default=0,
                   help="at most this many steps on the FOM's chi^2 after the verification (default 0: none; "
                        "experimental, see docs/calibration.md)")
    s.add_argument("--free", default=None, help="comma-separated parameters to calibrate (default: all but geometry)")
    s.add_argument("--hold", action="append", metavar="NAME=VALUE", help="value of a non-free surrogate input")
    s.add_argument("--quantities", default="force,volume_zp", help="fitted quantities (Eq. 16 terms)")
    s.add_argument("--validate", nargs="*", default=None, help="measurements predicted with the calibrated parameters")
    s.add_argument("--per-specimen", action="store_true",
                   help="calibrate every specimen of the (one) file at its own geometry and pool them: population "
                        "centre and between-specimen scatter, instead of fitting the mean curve")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--out", default="out/calibration")
    s.set_defaults(func=cmd_calibrate)

    s = sub.add_parser("screen", help="Morris / Sobol screening of the observables on a surrogate (SALib)")
    s.add_argument("model", help="surrogate model file")
    s.add_argument("--method", choices=["morris", "sobol"], default="morris")
    s.add_argument("--n", type=int, default=None, help="trajectories (Morris, default 200) or base samples (Sobol, 1024)")
    s.add_argument("--case", choices=["compression", "indentation"], default="compression")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--out", default="out/screening")
    s.set_defaults(func=cmd_screen)

    s = sub.add_parser("discrepancy", help="find where model and data disagree, name the missing effect, add it")
    s.add_argument("data", nargs="+", help="measurement files, one per (case, protocol)")
    s.add_argument("--calibration", default=None, help="tag of the calibration protocol (default: the first file)")
    s.add_argument("--surrogate", default=None, help="calibrate the baseline on this surrogate (else by the FOM)")
    s.add_argument("--free", default="c0,k_ref", help="baseline parameters refitted with each candidate")
    s.add_argument("--mesh", choices=list(MESH_LEVELS), default="coarse")
    s.add_argument("--out", default="out/discrepancy")
    s.set_defaults(func=cmd_discrepancy)

    s = sub.add_parser("pipeline", help="the main job: dataset, surrogate, screening, calibration, verification, report")
    s.add_argument("--preset", choices=["quick", "paper", "smoke", "accurate"], default="quick",
                   help="quick: committed campaign and model, 3 + 3 virtual oocytes (<= 10 min); paper: full campaign; "
                        "smoke: the tests' minimal run; accurate: quick on the gridded campaign, data and FOM on the "
                        "accurate time integration")
    s.add_argument("--out", default="out/pipeline")
    s.add_argument("--stage", default=None, help="rerun this stage alone (others are reused when up to date)")
    s.add_argument("--workers", type=int, default=2, help="Dask workers when the campaign is generated")
    s.set_defaults(func=cmd_pipeline)

    s = sub.add_parser("report", help="(re)write the HTML report of a pipeline folder")
    s.add_argument("dir", nargs="?", default="out/pipeline")
    s.set_defaults(func=cmd_report)
    return p


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's help ends with its default, where it has one worth showing."""

    def _get_help_string(self, action):
        h = action.help or ""
        if action.default in (None, False, argparse.SUPPRESS) or "default" in h:
            return h
        return super()._get_help_string(action)


def _with_defaults_in_help(parser):
    parser.formatter_class = _HelpFormatter
    for action in parser._actions:
        if action.help is None and action.choices and not isinstance(action, argparse._SubParsersAction):
            action.help = "one of " + ", ".join(map(str, action.choices))
        if isinstance(action, argparse._SubParsersAction):
            for sp in action.choices.values():
                _with_defaults_in_help(sp)
    return parser


def main(argv=None) -> int:
    parser = _with_defaults_in_help(build_parser())
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("skfem").setLevel(logging.WARNING)
    logging.getLogger("distributed").setLevel(logging.WARNING)
    try:
        from oomech import io
        for name in OUTPUT_OPTIONS:          # every output path is checked before any work
            if getattr(args, name, None):
                io.check_output(getattr(args, name), f"--{name}")
        return args.func(args)
    except OomechError as exc:
        print(f"oomech: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except OSError as exc:                   # I/O failures: one line, not a traceback
        where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"oomech: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return IO_EXIT_CODE


if __name__ == "__main__":
    sys.exit(main())
