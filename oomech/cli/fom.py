"""``oomech strip | simulate | params | fields | verify``: the full-order model."""
from __future__ import annotations

import logging
import sys
import time
from pathlib import Path

import numpy as np
import xarray as xr

from oomech import __version__, io, schema
from oomech.cli.common import add_solver_options, load_params, max_wall, solver_options, solver_table
from oomech.datasets.spec import GEOMETRY
from oomech.errors import InputError
from oomech.fom import mesh as mesh_mod
from oomech.fom import postprocess, zona
from oomech.fom import protocol as protocol_mod
from oomech.fom.mesh import DEFAULT_LEVEL, Geometry
from oomech.fom.mesh import LEVELS as MESH_LEVELS
from oomech.fom.parameters import SPECS, Parameters
from oomech.fom.simulate import simulate, summary
from oomech.fom.strip import strip_benchmark
from oomech.fom.verification import run_suite
from oomech.progress import Progress
from oomech.reports.verification import markdown

log = logging.getLogger("oomech")


def cmd_strip(args) -> int:
    from oomech.reports.strip import strip_dataset, strip_figure, strip_summary

    if not (1.0 < args.stretch <= 2.0):
        raise InputError("--stretch", f"allowed range is (1, 2], got {args.stretch}")
    params = load_params(args)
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
    params = load_params(args)
    geo = mesh_mod.Geometry(args.D, args.t_zp).check()
    prot = protocol_mod.named(args.protocol, geo.D)
    out = Path(args.out)
    with solver_options(), Progress(f"simulate {args.case} {prot.name}", prot.duration, "s") as bar:
        ds = simulate(args.case, prot, params, mesh=args.mesh, fields=args.fields, geometry=geo,
                      penalty=args.penalty, progress=None if args.quiet else (lambda t, t_end, wall: bar.update(t)),
                      solver=solver_table(args), max_wall=max_wall(args.max_wall, "--max-wall"))
    io.write_netcdf(ds, out)
    s = summary(ds)
    print(f"{args.case} {prot.name}: {s.line()}; status {ds.attrs['status']}; wrote {out}")
    if ds.attrs["status"] != "ok":
        print(f"oomech: error: solver failed: {ds.attrs['reason']} (converged part kept in {out})", file=sys.stderr)
        return 3
    return 0


def cmd_params(args) -> int:
    rows = [(s.name, f"{s.default:g}", s.unit, s.range_text(), s.description) for s in SPECS.values()]
    g = Geometry()
    rows += [(n, f"{getattr(g, n):g}", "um", f"[{GEOMETRY[n][0]:g}, {GEOMETRY[n][1]:g}] um", d) for n, d in
             (("D", "outer diameter (geometry; simulate --D)"), ("t_zp", "zona thickness (geometry; simulate --t-zp)"))]
    if args.name:
        rows = [r for r in rows if r[0] in args.name]
        unknown = sorted(set(args.name) - {r[0] for r in rows})
        if unknown:
            raise InputError("name", f"unknown parameter {unknown[0]!r}; 'oomech params' lists them")
    w = [max(len(r[i]) for r in rows + [("name", "default", "unit", "allowed", "")]) for i in range(4)]
    print("  ".join(h.ljust(w[i]) for i, h in enumerate(("name", "default", "unit", "allowed"))) + "  description")
    for r in rows:
        print("  ".join(r[i].ljust(w[i]) for i in range(4)) + "  " + r[4])
    print("SI units; set with --set NAME=VALUE or a --params TOML file.")
    return 0


def cmd_fields(args) -> int:
    from oomech import export
    from oomech.reports.fields import derived_dataset, j_figure

    path = Path(args.run)
    if not path.is_file():
        raise InputError("run", f"file not found: {path}")
    with xr.open_dataset(path) as ds:
        ds = ds.load()
    try:
        rf = postprocess.run_fields(ds)
    except InputError as exc:
        raise InputError("run", f"{path}: {exc.message}") from None
    a, cm, S, xs, cells, snaps = ds.attrs, rf.mesh, rf.spaces, rf.states, rf.cells, rf.snapshots
    out = Path(args.out)
    pvd, xdmf = export.write_series(out, S.node_xy.T, cells, snaps, ds.step_time.values)
    t_plot = float(a["protocol_times"][1]) if args.time is None else args.time
    k = int(np.argmin(np.abs(ds.step_time.values - t_plot)))
    u = xs[k][: S.n_u].reshape(-1, 2)[: cm.n_vertices]
    fig = j_figure(cm.p.T, cm.t.T, u, postprocess.element_J(S, xs[k]),
                   f"{a['case']}, t = {ds.step_time.values[k]:.1f} s, delta = {float(ds.delta_step[k]):.2f}")
    png = out / "J.png"
    io.save_figure(fig, png, dpi=130)
    sl = postprocess.scan_line(S, Parameters(schema.params_of(ds)), xs[k])
    ref_out, def_out = postprocess.nucleus_outline(S, xs[k])
    io.write_netcdf(derived_dataset(sl, ref_out, def_out, ds.step_time.values[k]), out / "derived.nc")
    print(f"wrote {pvd}, {xdmf} ({len(snaps)} snapshots), {png} and {out / 'derived.nc'} "
          f"(theta_def scan line, nucleus outline)")
    return 0


def cmd_verify(args) -> int:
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


def add_parsers(sub) -> None:
    """The sub-commands of this group on ``sub``."""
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
    s.add_argument("--mesh", choices=list(MESH_LEVELS), default=DEFAULT_LEVEL,
                   help="mesh level (default %(default)s, the converged default; oomech.fom.mesh.LEVELS)")
    s.add_argument("--D", type=float, default=142.71, help="outer diameter, um")
    s.add_argument("--t-zp", dest="t_zp", type=float, default=14.43, help="zona thickness, um")
    s.add_argument("--penalty", type=float, default=1.0, help="contact penalty, MPa/um")
    s.add_argument("--fields", action="store_true", help="store field snapshots (u, mu, p)")
    add_solver_options(s)
    s.add_argument("--max-wall", dest="max_wall", type=float, default=3600.0,
                   help="wall-time budget of the run, s (0: no limit); a run over it stops as failed with what "
                        "converged (default 3600)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--out", default="out/run.nc", help="netCDF output")
    s.set_defaults(func=cmd_simulate)

    s = sub.add_parser("params", help="the model's parameters: defaults (Table 1), units, allowed ranges")
    s.add_argument("name", nargs="*", help="only these parameters")
    s.set_defaults(func=cmd_params)

    s = sub.add_parser("fields", help="export field snapshots of a run (--fields) to VTU/XDMF and plot J")
    s.add_argument("run", help="netCDF written by 'oomech simulate --fields'")
    s.add_argument("--out", default="out/fields", help="output folder")
    s.add_argument("--time", type=float, default=None, help="time of the J plot, s (default: end of ramp)")
    s.set_defaults(func=cmd_fields)

    s = sub.add_parser("verify", help="FOM verification suite; writes verification.json and .md")
    s.add_argument("--quick", action="store_true", help="coarse meshes and small studies")
    s.add_argument("--out", default="out/verify", help="output folder")
    s.set_defaults(func=cmd_verify)
