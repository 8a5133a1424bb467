"""The ``oomech`` command line: it parses and calls; each verb group lives in its module
(:mod:`.fom`, :mod:`.data`, :mod:`.models`, :mod:`.analysis`, :mod:`.jobs`).

The verb modules import the stages they call at module level. Only the modules that draw
or write reports (``oomech.reports``, ``pipeline``, ``experiment``, ``export`` and the
stages that import them: matplotlib, rich and meshio take about a second to load) are
imported by the commands that use them, so that ``oomech --help`` and a command that
draws nothing do not load them; optional dependencies (torch, dask, SALib) are imported
by the stages where they are used. The price: importing this package loads the stages'
scipy, xarray and scikit-fem, 1.6-1.9 s on the 2-core machine against 0.8-0.9 s when every
command imported its stage itself (2026-12-25, three imports each, nothing else running)."""
from __future__ import annotations

import argparse
import logging
import sys

from oomech import __version__, io
from oomech.cli import analysis, data, fom, jobs, models
from oomech.errors import OomechError

#: options that name a file or folder a command writes (checked before the command runs)
OUTPUT_OPTIONS = ("out", "record")
#: exit code of an operating-system I/O failure (a disk full, a file vanished)
IO_EXIT_CODE = 4
#: exit code of a command that needs an optional dependency that is not installed
MISSING_EXIT_CODE = 5
#: top-level module -> the extra of pyproject.toml that installs it
OPTIONAL_MODULES = {"torch": "ml", "sklearn": "ml", "threadpoolctl": "ml", "dask": "campaign",
                    "distributed": "campaign", "SALib": "screen", "numba": "fast", "pymetis": "fast", "rich": "cli"}
#: the verb groups, in the order of ``oomech --help``
GROUPS = (fom, data, models, analysis, jobs)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="oomech", description="oomech: reduced-order and surrogate modelling of oocyte mechanics.")
    p.add_argument("--version", action="version", version=f"oomech {__version__}")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = p.add_subparsers(dest="command", required=True)
    for group in GROUPS:
        group.add_parsers(sub)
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
        for name in OUTPUT_OPTIONS:          # every output path is checked before any work
            if getattr(args, name, None):
                io.check_output(getattr(args, name), f"--{name}")
        return args.func(args)
    except OomechError as exc:
        print(f"oomech: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except ModuleNotFoundError as exc:       # an optional dependency: one line naming its extra
        top = (exc.name or "").split(".")[0]
        if top not in OPTIONAL_MODULES:
            raise
        extra = OPTIONAL_MODULES[top]
        print(f"oomech: error: this command needs {top}, an optional dependency: "
              f"pip install 'oomech[{extra}]' (or 'oomech[all]')", file=sys.stderr)
        return MISSING_EXIT_CODE
    except OSError as exc:                   # I/O failures: one line, not a traceback
        where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"oomech: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return IO_EXIT_CODE
