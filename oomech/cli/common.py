"""What the command groups share: parameter and solver options, number parsing."""
from __future__ import annotations

import contextlib
import logging
import math

from oomech.errors import InputError
from oomech.fom.parameters import Parameters, parse_assignments

log = logging.getLogger("oomech")


def load_params(args):
    overrides = parse_assignments(getattr(args, "set", None))
    if getattr(args, "params", None):
        return Parameters.from_toml(args.params, **overrides)
    return Parameters(overrides)


def solver_table(args) -> dict:
    """The solver table of the --substeps / --force-tol / --volume-tol options."""
    return {k: v for k, v in (("viscous_substeps", args.substeps), ("viscous_scheme", args.fibre_scheme),
                              ("viscous_stretch", getattr(args, "fibre_stretch", None)),
                              ("time_scheme", getattr(args, "time_scheme", None)),
                              ("force_tol", args.force_tol), ("volume_tol", args.volume_tol)) if v is not None}


def solver_options():
    """An invalid solver-table entry (field ``solver.<key>``) is reported under its option's name."""
    special = {"viscous_substeps": "--substeps", "viscous_scheme": "--fibre-scheme",
               "viscous_stretch": "--fibre-stretch"}
    return option_names(lambda field: special.get(field[7:], "--" + field[7:].replace("_", "-"))
                        if field.startswith("solver.") else None)


def add_solver_options(s):
    s.add_argument("--substeps", type=int, default=None,
                   help="sub-steps of the fibre update per time step (default 2)")
    s.add_argument("--fibre-scheme", dest="fibre_scheme", choices=("lagged", "implicit"), default=None,
                   help="fibre update: the stretch-ratio factor X at the end (implicit, backward Euler in 1/X, the "
                        "default) or the start (lagged, before FOM revision 3) of each sub-step")
    s.add_argument("--fibre-stretch", dest="fibre_stretch", choices=("path", "end"), default=None,
                   help="fibre sub-steps along the step's stretch path (path, the default: more sub-steps also "
                        "follow the loading) or at the end-of-step stretch (end, before FOM revision 3)")
    s.add_argument("--time-scheme", dest="time_scheme", choices=("backward_euler", "bdf2"), default=None,
                   help="time integration: backward Euler (first order, the default) or variable-step BDF2 (second "
                        "order; with --fibre-scheme implicit and --substeps 1)")
    s.add_argument("--force-tol", dest="force_tol", type=float, default=None,
                   help="local-error step control: largest local error of the force per step, uN (default 0.5, "
                        "at most 2 %% of the peak force so far; 0: off)")
    s.add_argument("--volume-tol", dest="volume_tol", type=float, default=None,
                   help="local-error step control: largest local error of the volumes per step, V/V0 (default 2.5e-4; 0: off)")


def max_wall(value, flag):
    """A wall-time budget option (s; 0: no limit) as simulate()'s ``max_wall``."""
    if value is None:
        return None
    if not (math.isfinite(value) and value >= 0):
        raise InputError(flag, f"allowed range is [0, inf) s (0: no limit), got {value!r}")
    return None if value == 0 else float(value)


def float_assignments(items, option):
    """NAME=VALUE strings to floats (names checked by the model that takes them)."""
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


@contextlib.contextmanager
def option_names(names):
    """An input error of a library field is reported under the option that set it;
    ``names``: field -> option, a dict or a function (None: keep the field)."""
    rename = names.get if isinstance(names, dict) else names
    try:
        yield
    except InputError as exc:
        opt = rename(exc.field)
        if opt is not None:
            raise InputError(opt, exc.message) from None
        raise
