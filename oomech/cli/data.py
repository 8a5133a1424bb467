"""``oomech import | dataset ... | synth``: measurements and FOM campaigns."""
from __future__ import annotations

import logging

import numpy as np

from oomech import io
from oomech.cli.common import add_solver_options, load_params, max_wall, option_names, solver_options, solver_table
from oomech.datasets import campaign, compare, measurements, store
from oomech.datasets import spec as spec_mod
from oomech.errors import InputError
from oomech.fom.mesh import LEVELS as MESH_LEVELS
from oomech.fom.parameters import parse_assignments
from oomech.progress import Progress
from oomech.surrogate import acquisition, curves, modelfile

log = logging.getLogger("oomech")


def cmd_import(args) -> int:
    t0 = args.t0
    if t0 != "auto":
        try:
            t0 = float(t0)
        except ValueError:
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


def cmd_dataset_generate(args) -> int:
    spec = spec_mod.load(args.spec)
    if args.workers is not None and not 1 <= args.workers <= 256:
        raise InputError("--workers", f"allowed range is [1, 256], got {args.workers}")

    with Progress(f"campaign {spec.name}", None, "runs") as bar:
        first = [True]

        def progress(done, total, elapsed, eta, res):
            # the first report follows this session's first run: what came before was resumed
            bar.update(done, f"last {res['key']}: {res['status']}", total=total, start=done - 1 if first[0] else None)
            first[0] = False

        path = campaign.generate(spec, args.out, scheduler=args.scheduler, workers=args.workers,
                                 progress=None if args.quiet else progress,
                                 task_time_limit=max_wall(args.task_time_limit, "--task-time-limit"))
    ds = store.open_campaign(path)
    print(store.info(ds))
    print(f"wrote {path}")
    return 0


def cmd_dataset_info(args) -> int:
    ds = store.open_campaign(args.file)
    print(store.info(ds))
    return 0


def cmd_dataset_enrich(args) -> int:
    base = spec_mod.load(args.spec)
    model = modelfile.load(args.surrogate)
    if model.meta.get("dataset_hash") != base.hash:
        log.warning("the surrogate learned campaign %s, the spec is %s (same box: scoring anyway)",
                    model.meta.get("dataset_hash"), base.hash)
    cs = None
    if args.acquisition == "error" and args.campaign is not None:
        cs = curves.from_campaign(store.open_campaign(args.campaign))
    with option_names({"surrogate": "--surrogate", "campaign": "--campaign", "power": "--power"}):
        prop = acquisition.propose(base, model, args.samples, args.acquisition, args.quantity, args.candidates,
                                   args.min_distance, args.power, args.seed, cs, args.name)
    sel = prop.selection
    if sel.index.size < args.samples:
        log.warning("only %d of %d samples keep --min-distance %g: pass a smaller distance or more candidates",
                    sel.index.size, args.samples, args.min_distance)
    io.write_text(spec_mod.dumps(prop.spec), args.out)
    print(f"picked {sel.index.size} of {args.candidates} candidates ({prop.what} "
          f"{sel.score.max():.4g} .. {sel.score.min():.4g}; candidates' median {np.median(prop.candidate_scores):.4g}; "
          f"{sel.skipped_close} passed over as too close); wrote {args.out}")
    return 0


def cmd_dataset_compare(args) -> int:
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


def cmd_synth(args) -> int:
    from oomech.datasets import synth

    if not 1 <= args.n <= 1000:
        raise InputError("--n", f"allowed range is [1, 1000], got {args.n}")
    if not 0.05 <= args.pixel <= 10.0:
        raise InputError("--pixel", f"allowed range is [0.05, 10] um, got {args.pixel}")
    params = load_params(args)
    hidden = parse_assignments(args.hidden)
    if hidden:
        params.replace(**hidden)                      # validates names and ranges now
    spec = synth.SynthSpec(n_specimens=args.n, case=args.case, protocol=args.protocol, pixel_um=args.pixel,
                           mesh=args.mesh, seed=args.seed, force_noise_uN=args.noise,
                           solver=tuple(solver_table(args).items()))
    with solver_options():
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


def add_parsers(sub) -> None:
    """The sub-commands of this group on ``sub``."""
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
    add_solver_options(s)
    s.set_defaults(func=cmd_synth)
