"""Solver tables: the numerical settings of a FOM run as plain data (a campaign's
[solver], ``simulate(..., solver=...)``), split into tolerance overrides and Stepping
fields. No heavy imports: campaign specs load it."""
from __future__ import annotations

import numpy as np

from oomech.errors import InputError

#: keys of a solver table (a campaign's [solver], ``simulate(..., solver=...)``) and their
#: allowed ranges (integers where the low end is an int): overrides of oomech.tolerances
#: (SOLVER_TOLERANCES) and fields of Stepping (the rest; force_tol in uN and volume_tol in
#: V/V0 switch on the local-error step control)
SOLVER_RANGES = {"newton_maxiter": (1, 1000), "newton_rtol": (1e-16, 1e-2), "linesearch_max": (0, 100),
                 "viscous_substeps": (1, 1000), "max_delta_step": (1e-6, 1.0), "slow_rate": (0.0, 100.0),
                 "slow_factor": (1.0, 100.0), "dt_hold_initial": (1e-8, 1e4),
                 "dt_max": (1e-6, 1e6), "max_cuts": (0, 100), "dt_min": (1e-15, 1.0), "force_tol": (1e-9, 1e6), "volume_tol": (1e-12, 1.0),
                 "force_rtol": (1e-9, 1.0), "force_tol_min": (0.0, 1e6), "max_failures": (1, 100000)}
SOLVER_TOLERANCES = ("newton_maxiter", "newton_rtol", "linesearch_max", "viscous_substeps", "viscous_scheme",
                     "viscous_stretch", "time_scheme")
#: Stepping fields that a solver table switches off with 0
SWITCHABLE = ("force_tol", "volume_tol", "force_rtol", "max_failures")
#: keys of a solver table that take one of a few words (overrides of oomech.tolerances)
SOLVER_CHOICES = {"viscous_scheme": ("lagged", "implicit"), "viscous_stretch": ("end", "path"),
                  "time_scheme": ("backward_euler", "bdf2")}


def solver_settings(table) -> tuple[dict, dict]:
    """A solver table split into (oomech.tolerances overrides, Stepping keywords), each
    value checked against :data:`SOLVER_RANGES` (InputError names ``solver.<key>``) and
    cast to int where the range is integral."""
    tol, step = {}, {}
    for k, v in dict(table or {}).items():
        if k in SOLVER_CHOICES:
            if v not in SOLVER_CHOICES[k]:
                raise InputError(f"solver.{k}", f"must be one of {', '.join(SOLVER_CHOICES[k])}, got {v!r}")
            tol[k] = v
            continue
        if k not in SOLVER_RANGES:
            raise InputError(f"solver.{k}", f"unknown key; allowed: {', '.join(sorted(SOLVER_RANGES | SOLVER_CHOICES))}")
        if k in SWITCHABLE and isinstance(v, (int, float)) and not isinstance(v, bool) and v == 0:
            step[k] = None                       # 0: the control is off
            continue
        lo, hi = SOLVER_RANGES[k]
        integral = isinstance(lo, int)
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
                or not (lo <= v <= hi) or (integral and v != int(v)):
            raise InputError(f"solver.{k}", f"allowed range is [{lo:g}, {hi:g}]{' (integer)' if integral else ''}"
                                            f"{' or 0 (off)' if k in SWITCHABLE else ''}, got {v!r}")
        (tol if k in SOLVER_TOLERANCES else step)[k] = int(v) if integral else float(v)
    if tol.get("time_scheme") == "bdf2" and tol.get("viscous_substeps", 1) != 1:
        raise InputError("solver.viscous_substeps", f"BDF2 (time_scheme) takes one fibre update per step, got "
                                                    f"{tol['viscous_substeps']}")
    return tol, step


#: the accurate time integration (``oomech verify``'s second time study, the substepped
#: reference campaign): sub-steps of the fibre update per step (``tolerances``) and the
#: local-error tolerances of the step control (Stepping.force_tol, uN; volume_tol, V/V0)
ACCURATE = {"viscous_substeps": 8, "force_tol": 0.5, "volume_tol": 5e-4}

#: the defaults before FOM revision 3 (one lagged fibre update per step at the end-of-step
#: stretch, ramp steps of delta 0.02, no local-error control): 12 % of the peak force off
#: the converged curve, several times cheaper; for tests and quick looks, and to
#: reproduce campaigns made before revision 3 (with their mesh)
FAST = {"viscous_scheme": "lagged", "viscous_substeps": 1, "viscous_stretch": "end", "max_delta_step": 0.02,
        "slow_factor": 1.0, "force_tol": 0, "volume_tol": 0, "force_rtol": 0}


#: what revision 4's defaults differ by from today's (revision 5 doubled the ramp cap on
#: slow moving segments, bounded the force tolerance by 2 % of the peak force and halved the
#: volume tolerance)
REVISION4 = {"slow_factor": 1.0, "force_rtol": 0, "volume_tol": 5e-4}
#: what revision 3's defaults differ by from today's (revision 4 halved the ramp steps;
#: its mesh change is the mesh's, recorded by every run and campaign)
REVISION3 = {"max_delta_step": 0.005, "slow_factor": 1.0, "force_rtol": 0, "volume_tol": 5e-4}


def of_revision(table, revision: int) -> dict:
    """The solver table that reproduces runs made by FOM revision ``revision`` with
    ``table`` (a campaign's [solver], a model's FOM table): the defaults of that revision
    (before 3 :data:`FAST`'s, at 3 :data:`REVISION3`'s, at 4 :data:`REVISION4`'s) fill
    what ``table`` leaves out."""
    table = dict(table or {})
    revision = int(revision)
    if revision < 3:
        return FAST | table
    return {3: REVISION3, 4: REVISION4}.get(revision, {}) | table
