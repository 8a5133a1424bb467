"""Validation predictions (the paper's Sec. 4.2.3): the full model at the calibrated
parameters predicts protocols that were not fitted; errors per protocol."""
from __future__ import annotations

import numpy as np

from oomech.calibration import models
from oomech.calibration import objective as objective_mod
from oomech.errors import InputError


def predict_protocols(space, u, targets, mesh: str = "coarse", surrogate=None, solver=None) -> dict:
    """FOM (and surrogate) at unit vector ``u`` of ``space`` for each target:
    tag -> {"fom": quality, "pred": FOM curves, "surrogate": quality, "surrogate_pred"}.
    ``mesh`` and ``solver`` (solver table) choose the FOM."""
    u = np.asarray(u, float)
    out = {}
    for t in targets:
        fm = models.FomModel(space.box, [t], space, mesh=mesh, solver=solver)
        pred = [{q: np.asarray(v)[0] for q, v in p.items()} for p in fm.predict(u[None, :])]
        entry = {"fom": objective_mod.fit_quality([t], pred)[t.tag], "pred": pred[0]}
        if surrogate is not None:
            try:
                sm = models.surrogate_model(surrogate, [t], space)
                sp = [{q: np.asarray(v)[0] for q, v in p.items()} for p in sm.predict(u[None, :])]
                entry["surrogate"] = objective_mod.fit_quality([t], sp)[t.tag]
                entry["surrogate_pred"] = sp[0]
            except Exception as exc:          # e.g. a protocol the surrogate was not trained on
                entry["surrogate_error"] = str(exc)
        out[t.tag] = entry
    return out


def truth_space(space, truth: dict):
    """The calibration's ``space`` with its held values replaced by ``truth`` where it
    names them, and the unit vector of ``truth``'s free values: where the FOM at the
    parameters synthetic data scatter around is evaluated (its R² on the data is what a
    perfect calibration would reach, given their specimen scatter and sensor noise)."""
    missing = [n for n in space.free if n not in truth]
    if missing:
        raise InputError("truth", f"no true value for the free parameter(s) {', '.join(missing)}")
    held = {k: (float(truth[k]) if k in truth else v) for k, v in space.held.items()}
    ts = models.ParameterSpace(space.box, space.free, held)
    return ts, ts.unit_of({n: float(truth[n]) for n in space.free})
