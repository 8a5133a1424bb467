"""Which calibration a data set gets, and what the FOM is refused before any run.

* :func:`choose`: the surrogate search (FOM-verified) where a surrogate covers every
  target (its load case and protocol, the same breakpoints at the target's diameter, the
  target's geometry inside its box or at its fixed value; for a history surrogate, any
  protocol inside its history class), else the FOM in the loop; the answer says why.
* :func:`check_fom_runnable`: a target whose protocol the FOM cannot run is refused:
  a protocol that cannot be resolved, or one that compresses beyond :data:`MAX_DELTA`,
  the largest strain the FOM has been run to and converged on both load cases here.
* :func:`calibrate`: the check, the choice and the chosen calibration, one answer
  (:class:`Routed`) for either route.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from oomech.calibration import fom_fit, workflow
from oomech.calibration import objective as objective_mod
from oomech.datasets.inputs import defaults
from oomech.datasets.spec import ProtocolSpec
from oomech.errors import InputError
from oomech.fom import protocol as protocol_mod
from oomech.fom.mesh import DEFAULT_LEVEL
from oomech.surrogate import history

#: the largest global strain delta = u/D a calibration's FOM runs are allowed to reach
#: (the paper's protocols reach 0.6; coarse-mesh ramps at 5.25 um/s converge to 0.85 on
#: both load cases: benchmarks/studies/deep_ramps/deep_ramps.json)
MAX_DELTA = 0.8
#: relative difference of breakpoint times below which a surrogate's protocol is the data's
PROTOCOL_RTOL = 1e-3
#: relative difference of a geometry a surrogate holds fixed below which it stands for the
#: data's (2 %: 0.3 um of a 14.4 um zona, about the pixel size the thickness is read at)
GEOMETRY_RTOL = 0.02


@dataclasses.dataclass(frozen=True)
class Route:
    name: str            # "surrogate" or "fom"
    reason: str


def check_fom_runnable(targets) -> None:
    """Refuse, naming the target and field, what the FOM cannot run (before any run)."""
    for t in targets:
        try:
            prot = protocol_mod.named(t.protocol, t.D)
        except InputError as exc:
            raise InputError(f"{t.tag}: {exc.field}", exc.message) from None
        peak = float(np.max(prot.delta))
        if peak > MAX_DELTA:
            raise InputError(f"{t.tag}: protocol.delta", f"reaches {peak:g}; the FOM is run to delta <= {MAX_DELTA:g} "
                                                         f"(larger compressions are not verified to converge)")


def _covers(surrogate, t) -> str:
    """'' if ``surrogate`` can stand for the FOM on target ``t``, else why not. A history
    surrogate covers a target whose case it knows and whose protocol is in its class; a
    fixed-protocol one, a target of one of its protocols with the same breakpoints."""
    if isinstance(surrogate, history.HistoryModel):
        try:
            prot = protocol_mod.named(t.protocol, t.D)
        except InputError as exc:
            return f"{t.tag}'s protocol cannot be read: {exc}"
        why = surrogate.refusal(t.case, prot, {"D": t.D, "t_zp": t.t_zp}, rtol=GEOMETRY_RTOL)
        return f"{t.tag}: {why}" if why else ""
    tags = list(surrogate.protocols)
    if t.tag not in surrogate.protocols:
        return f"it knows {', '.join(tags)}, not {t.tag}"
    p = surrogate.protocols[t.tag]
    have = ProtocolSpec(p["kind"], tuple((k, v) for k, v in p["options"])).build(t.D)
    try:
        want = protocol_mod.named(t.protocol, t.D)
    except InputError:
        want = None
    if want is not None and (want.times.shape != have.times.shape
                             or not np.allclose(want.times, have.times, rtol=PROTOCOL_RTOL)
                             or not np.allclose(want.delta, have.delta, rtol=PROTOCOL_RTOL, atol=1e-9)):
        return f"its {t.tag} has other breakpoints than the data's protocol"
    held = {g: float(surrogate.fixed.get(g, defaults([g])[g])) for g in ("D", "t_zp")}
    why = surrogate.box.geometry_refusal({"D": t.D, "t_zp": t.t_zp}, held, GEOMETRY_RTOL)
    return f"{t.tag}'s {why}" if why else ""


def choose(surrogate, targets) -> Route:
    """The surrogate search where ``surrogate`` covers every target, else the FOM in the loop."""
    if surrogate is None:
        return Route("fom", "no surrogate given")
    for t in targets:
        why = _covers(surrogate, t)
        if why:
            return Route("fom", f"the surrogate does not cover the data: {why}")
    return Route("surrogate", "the surrogate covers every target's protocol and geometry")


@dataclasses.dataclass(frozen=True)
class Routed:
    """A calibration and the route that made it: ``result`` is a
    :class:`oomech.calibration.workflow.CalibrationResult` (surrogate search, FOM-verified)
    or a :class:`oomech.calibration.fom_fit.FomCalibration` (the FOM in the loop);
    ``mesh``: the FOM mesh of its fit or verification."""
    route: Route
    result: object
    mesh: str

    @property
    def space(self):
        return self.result.space

    @property
    def fit(self):
        return self.result.fit

    @property
    def laplace(self):
        return self.result.laplace

    @property
    def u(self):
        """The estimate's unit coordinates: the FOM-verified point where there is one."""
        ver = getattr(self.result, "verification", None)
        return ver.u if ver is not None else self.result.fit.u


def calibrate(targets, surrogate=None, model: str = "auto", free=None, held=None,
              objective=objective_mod.Objective(), mesh: str | None = None, workers: int | None = None,
              start_mesh: str | None = "coarse", max_nfev: int = 30, progress=None, **search) -> Routed:
    """Calibrate ``targets``: refused first where the FOM cannot run them; then the
    surrogate search (FOM-verified; ``search``: the options of
    :func:`oomech.calibration.workflow.run`) where ``surrogate`` covers every target and
    ``model`` is not "fom", else the FOM in the loop (:func:`oomech.calibration.fom_fit.calibrate`:
    ``free`` default c0, k_ref; ``mesh`` default ``fom.mesh.DEFAULT_LEVEL``, fitted on ``start_mesh`` first).
    ``mesh`` of the surrogate route is its verification's (default coarse); ``search``
    is not used on the FOM route."""
    if model not in ("auto", "surrogate", "fom"):
        raise InputError("--model", f"must be 'surrogate' (search on a surrogate, the FOM verifies) or 'fom' (the "
                                    f"FOM in the loop), got {model!r}")
    check_fom_runnable(targets)
    r = Route("fom", "--model fom") if model == "fom" else choose(surrogate, targets)
    if r.name == "fom":
        mesh = mesh or DEFAULT_LEVEL
        res = fom_fit.calibrate(targets, free=tuple(free) if free else ("c0", "k_ref"), held=held, objective=objective,
                                mesh=mesh, workers=workers, max_nfev=max_nfev, progress=progress,
                                start_mesh=start_mesh)
        return Routed(r, res, mesh)
    mesh = mesh or "coarse"
    res = workflow.run(surrogate, targets, free=tuple(free) if free else None, held=held, objective=objective,
                       mesh=mesh, progress=progress, **search)
    return Routed(r, res, mesh)
