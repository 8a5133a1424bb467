"""The ``oomech`` command line."""
from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

from oomech.errors import OomechError

log = logging.getLogger("oomech")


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
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except OomechError as exc:
        print(f"oomech: error: {exc}", file=sys.stderr)
        return exc.exit_code


if __name__ == "__main__":
    sys.exit(main())
