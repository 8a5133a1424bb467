"""Numerical tolerances in one overridable place.

Every algorithm reads its defaults from :data:`defaults`; a caller may override them
for a block of code with :func:`override`::

    with override(viscous_rtol=1e-14):
        ...
"""
from __future__ import annotations

import contextlib
import dataclasses


@dataclasses.dataclass(frozen=True)
class Tolerances:
    #: relative tolerance of the implicit fibre-viscosity update (on the residual, scaled by s_n)
    viscous_rtol: float = 1e-13
    #: maximum Newton iterations of the local viscous update
    viscous_maxiter: int = 100
    #: equal sub-steps of the local fibre update within one time step (ZonaPellucida.response)
    viscous_substeps: int = 2
    #: where each fibre sub-step takes the stretch-ratio factor X = exp(-beta (1/s - 1))
    #: of Eq. 12: "implicit" (the default since FOM revision 3: at its end, backward Euler
    #: in w = 1/X, whose rate has no exponential) or "lagged" (at its start: every campaign
    #: and model made before revision 3; 4.5 times farther from the converged curve at one
    #: update per step); see ZonaPellucida.update
    viscous_scheme: str = "implicit"
    #: the fibre stretch each sub-step takes: "path" (the default since revision 3:
    #: sub-step k of m at lam_k^2 = lam_n^2 + (k/m) (lam^2 - lam_n^2), so the fibres relax
    #: along the loading within the step and the ramp's time error falls with the
    #: sub-steps) or "end" (the end-of-step stretch, before revision 3); see
    #: ZonaPellucida.response
    viscous_stretch: str = "path"
    #: time integration of the FE step: "backward_euler" (first order; every committed
    #: campaign and model) or "bdf2" (variable-step BDF2, second order, started with a
    #: backward-Euler step on each protocol segment; needs one fibre update per step),
    #: see oomech.fom.solver.integrate
    time_scheme: str = "backward_euler"
    #: tolerance of scalar material-point equilibrium solves (e.g. sigma_rr = 0 in the strip)
    point_rtol: float = 1e-12
    point_maxiter: int = 100
    #: Newton's method of the FE step: residual tolerance relative to the internal-force scale.
    #: 1e-6 leaves the curves within 2.2e-6 % of peak force and 8e-7 pp of ZP volume of
    #: those at 1e-9, at 3.34 instead of 3.99 iterations a step (0.89x the CPU time); 1e-5
    #: moves them by 0.09 % (the step control takes other steps). The graded mesh's
    #: compression relaxation, docs/studies/2026-12-23-time-error-at-the-soft-corner.md
    newton_rtol: float = 1e-6
    #: the same for the POD-Galerkin ROM's reduced Newton, kept at its former value (only
    #: the FOM's was measured). Bases that keep modes down to 1e-12 of the energy
    #: (tests/test_galerkin.py) need snapshots solved tighter than the FOM's default
    reduced_newton_rtol: float = 1e-9
    #: absolute floors of the momentum (µN) and fluid/pressure (µm³) residuals
    newton_atol_force: float = 1e-10
    newton_atol_volume: float = 1e-10
    newton_maxiter: int = 25
    #: halvings of the backtracking line search, which starts only when the full Newton
    #: step is unusable or raises the scaled residual more than ``linesearch_growth`` times
    linesearch_max: int = 8
    linesearch_growth: float = 10.0
    #: largest displacement change (max over the dofs, relative to the specimen diameter)
    #: of one reduced (POD-Galerkin) Newton step: a longer step is shortened to it before
    #: the line search. Trial points tens of um away make the local fibre update crawl
    #: (seconds per evaluation); the FOM's Newton steps stay far below this.
    reduced_newton_max_du: float = 0.05
    #: relative agreement of two campaigns' reference time grids (the ``phase_*`` coordinates)
    #: for their curves to be combined: both come from the same rule, scaled from a sample's
    #: D, so they differ by round-off (5.7e-14 s on the 316 s relaxation grid, measured)
    grid_rtol: float = 1e-12


defaults = Tolerances()


def get() -> Tolerances:
    return defaults


@contextlib.contextmanager
def override(**changes):
    """Temporarily replace some tolerances (restored on exit, also on error)."""
    global defaults
    old = defaults
    defaults = dataclasses.replace(old, **changes)
    try:
        yield defaults
    finally:
        defaults = old
