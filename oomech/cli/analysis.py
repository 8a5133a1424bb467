"""``oomech calibrate | screen | discrepancy``: from measurements to parameters and missing physics."""
from __future__ import annotations

import json
import logging
from pathlib import Path

from oomech import io
from oomech.calibration import screening, targets
from oomech.cli.common import float_assignments
from oomech.errors import InputError
from oomech.fom.mesh import DEFAULT_LEVEL
from oomech.fom.mesh import LEVELS as MESH_LEVELS
from oomech.progress import Progress
from oomech.surrogate import modelfile

log = logging.getLogger("oomech")


def cmd_calibrate(args) -> int:
    from oomech.calibration import objective, route, validation
    from oomech.reports import calibration as report
    from oomech.reports import fom_calibration as fom_report

    quantities = tuple(q.strip() for q in args.quantities.split(","))
    for q in quantities:
        if q not in ("force", "volume_zp", "volume_op"):
            raise InputError("--quantities", f"entries must be force, volume_zp or volume_op; got {q!r}")
    free = tuple(f.strip() for f in args.free.split(",")) if args.free else None
    tg = [targets.load(p) for p in args.data]
    val = [targets.load(p) for p in (args.validate or [])]
    route.check_fom_runnable(tg + val)                   # before any run
    sur = modelfile.load_any(args.surrogate) if args.surrogate and args.model != "fom" else None
    chosen = route.Route("fom", "--model fom") if args.model == "fom" else route.choose(sur, tg)
    if chosen.name == "fom" and (args.per_specimen or args.validate or args.polish or args.mesh_error):
        raise InputError("--model", "the FOM route fits the mean curves only (no --per-specimen, --validate, "
                                    "--polish or --mesh-error yet)")
    log.info("calibration route: %s (%s)", "the FOM in the loop" if chosen.name == "fom" else
             "surrogate search, FOM-verified", chosen.reason)
    obj = objective.Objective(quantities=quantities)
    held = float_assignments(args.hold, "--hold")
    with Progress("calibrate: FOM runs", None, "runs") as bar:
        def progress(n, tag):
            bar.update(n, f"last {tag}")
        if args.per_specimen:
            return _calibrate_specimens(args, sur, free, quantities, progress)
        # the surrogate route's search options (verify, seed, polish, mesh_error) go to its search only
        res = route.calibrate(tg, sur, args.model, free=free, held=held, objective=obj, mesh=args.mesh,
                              workers=args.workers, start_mesh=None if args.start_mesh == "none" else args.start_mesh,
                              progress=progress, verify=args.verify, seed=args.seed, polish=args.polish,
                              mesh_error=args.mesh_error)
    if chosen.name == "fom":
        s = fom_report.write(res.result, args.out, chosen.reason)
        for e in res.result.estimates:
            print(f"  {e.name} = {e.value:.4g}  95 % [{e.interval[0]:.4g}, {e.interval[1]:.4g}]  {e.status}")
        print(f"route: {s['route']} ({chosen.reason}); {res.result.fom_runs} FOM runs, {res.result.seconds:.0f} s; "
              f"wrote {args.out}/parameters.toml, calibration.json, fit.png")
        return 0
    table = report.write(res.result, args.out)
    if val:
        pv = validation.predict_protocols(res.space, res.u, val, mesh=res.mesh, surrogate=sur)
        io.write_json({k: {kk: vv for kk, vv in v.items() if not kk.endswith("pred")} for k, v in pv.items()},
                      Path(args.out) / "validation.json")
    print(report.markdown(table))
    if val:
        print("validation predictions (FOM at the calibrated parameters):")
        for k, v in pv.items():
            print(f"  {k}: " + json.dumps({kk: round(x, 4) for kk, x in v["fom"].items()}))
    print(f"route: surrogate search, FOM-verified ({chosen.reason}); wrote {args.out}/parameters.toml, "
          f"calibration.nc, verification.md/.json, fit.png")
    return 0


def _calibrate_specimens(args, sur, free, quantities, progress) -> int:
    """``calibrate --per-specimen``: every specimen of one measurement file at its own
    geometry, then the population (calibration.population)."""
    from oomech.calibration import objective, population
    from oomech.reports import calibration as report

    if len(args.data) != 1 or args.validate:
        raise InputError("--per-specimen", "takes exactly one measurement file and no --validate")
    tg = targets.load_specimens(args.data[0])
    pop = population.calibrate_specimens(sur, tg, free=free, held=float_assignments(args.hold, "--hold"),
                                         objective=objective.Objective(quantities=quantities), verify=args.verify,
                                         mesh=args.mesh or "coarse", seed=args.seed, polish=args.polish,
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
    from oomech.reports import calibration as report

    sur = modelfile.load_any(args.model)
    ds = screening.screen(sur, args.method, n=args.n, seed=args.seed, case=args.case, protocol=args.protocol)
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


def cmd_discrepancy(args) -> int:
    from oomech.discrepancy import workflow
    from oomech.reports import discrepancy as report

    if not 0.0 < args.alpha <= 0.5:
        raise InputError("--alpha", f"allowed range is (0, 0.5], got {args.alpha:g}")
    tg = [targets.load(p) for p in args.data]
    if len({t.tag for t in tg}) != len(tg):
        raise InputError("data", "one measurement file per (case, protocol)")
    if len(tg) < 2:
        raise InputError("data", "needs at least two protocols (one to calibrate, others to compare)")
    sur = None
    if args.surrogate:
        sur = modelfile.load(args.surrogate)
    free = tuple(f.strip() for f in args.free.split(","))
    settings = workflow.Settings(free=free, mesh=args.mesh, calibration=args.calibration, alpha=args.alpha,
                                 propose=not args.no_propose, **({"nuisances": ()} if args.no_geometry_errors else {}))
    res = workflow.run(tg, settings, surrogate=sur, progress=lambda n, tag: log.info("FOM run %d (%s)", n, tag))
    f = report.write(res, args.out)
    print(report.markdown(f))
    print(f"{res.fom_runs} FOM runs, {res.seconds:.0f} s; wrote {args.out}/discrepancy.json, .md and gap.png")
    return 0


def add_parsers(sub) -> None:
    """The sub-commands of this group on ``sub``."""
    s = sub.add_parser("calibrate", help="calibrate against measured data: surrogate search, FOM verification")
    s.add_argument("data", nargs="+", help="measurement netCDF(s) (oomech synth or the CSV import) to fit")
    s.add_argument("--model", choices=["surrogate", "fom"], default="surrogate",
                   help="surrogate: search on --surrogate, the FOM verifies; fom: least squares with the FOM in the "
                        "loop (any protocol; taken when no --surrogate is given)")
    s.add_argument("--surrogate", required=False, help="surrogate model file")
    s.add_argument("--verify", choices=["fom", "none"], default="fom")
    s.add_argument("--mesh", choices=list(MESH_LEVELS), default=None,
                   help=f"FOM mesh: of the fits on the FOM route (default {DEFAULT_LEVEL}, converged) and of the "
                        "verification on the surrogate route (default coarse, the committed surrogates' campaigns')")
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
    s.add_argument("--start-mesh", dest="start_mesh", choices=["none", *MESH_LEVELS], default="coarse",
                   help="FOM route: fit on this mesh first, then on --mesh from its optimum (none: on --mesh only)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--workers", type=int, default=None,
                   help="processes for the FOM route's runs (default: 2 where there are 2 cores)")
    s.add_argument("--out", default="out/calibration")
    s.set_defaults(func=cmd_calibrate)

    s = sub.add_parser("screen", help="Morris / Sobol screening of the observables on a surrogate (SALib)")
    s.add_argument("model", help="surrogate model file (fixed-protocol or history)")
    s.add_argument("--method", choices=["morris", "sobol"], default="morris")
    s.add_argument("--protocol", default=None, help="with a history surrogate: the protocol to screen under (a name "
                                                    "or a two-column file: time s, delta)")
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
    s.add_argument("--alpha", type=float, default=0.01,
                   help="false-alarm rate of naming an effect where none is missing, (0, 0.5] (default 0.01)")
    s.add_argument("--no-propose", action="store_true",
                   help="where two candidates explain the data alike, do not rank the experiments that would "
                        "separate them (about 16 more FOM runs)")
    s.add_argument("--no-geometry-errors", action="store_true",
                   help="do not weigh errors of the stated ZP thickness and diameter beside the physical effects "
                        "(where the geometry is known exactly; 6 or more fewer FOM runs)")
    s.add_argument("--out", default="out/discrepancy")
    s.set_defaults(func=cmd_discrepancy)
