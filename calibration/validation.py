"""Validation predictions (the paper's Sec. 4.2.3): the full model at the calibrated
parameters predicts protocols that were not fitted; errors per protocol."""
from __future__ import annotations

import numpy as np

from oomech.calibration import models, objective as objective_mod


def predict_protocols(result, targets, mesh: str = "coarse", surrogate=None) -> dict:
    """tag -> {"fom": quality, "surrogate": quality (if given), "pred": FOM curves}."""
    u = result.verification.u if result.verification is not None else result.fit.u
    out = {}
    for t in targets:
        fm = models.FomModel(result.space.box, [t], result.space, mesh=mesh)
        pred = [{q: np.asarray(v)[0] for q, v in p.items()} for p in fm.predict(u[None, :])]
        entry = {"fom": objective_mod.fit_quality([t], pred)[t.tag], "pred": pred[0]}
        if surrogate is not None:
            try:
                sm = models.SurrogateModel(surrogate, [t], result.space)
                sp = [{q: np.asarray(v)[0] for q, v in p.items()} for p in sm.predict(u[None, :])]
                entry["surrogate"] = objective_mod.fit_quality([t], sp)[t.tag]
                entry["surrogate_pred"] = sp[0]
            except Exception as exc:          # e.g. a protocol the surrogate was not trained on
                entry["surrogate_error"] = str(exc)
        out[t.tag] = entry
    return out
