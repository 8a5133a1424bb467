"""Scalar observables of predicted curves (batched), for screening and reports.

On the protocol-aligned grid: the peak force is the force at the end of the ramp
(breakpoint 1), the relaxed force the force at the end of the hold, xi the ZP volume
overshoot (V_end of ramp - V_end) / V_end, and the dissipated work per cycle the loop
area of F against the approach u = delta D (pJ = uN um).
"""
from __future__ import annotations

import numpy as np

from oomech.datasets.spec import ProtocolSpec

UNITS = {"peak_force": "uN", "relaxed_force": "uN", "volume_zp_ramp_end": "1", "volume_zp_hold_end": "1",
         "xi": "1", "work_per_cycle": "pJ"}


def relaxation_observables(F, V, bp) -> dict:
    k = int(bp[1])
    return {"peak_force": F[:, k], "relaxed_force": F[:, -1], "volume_zp_ramp_end": V[:, k],
            "volume_zp_hold_end": V[:, -1], "xi": (V[:, k] - V[:, -1]) / V[:, -1]}


def cyclic_work(F, delta, D) -> np.ndarray:
    """Loop area (pJ) of each row; ``delta`` (points,) or (n, points), D (n,) um."""
    u = np.atleast_2d(delta) * np.asarray(D, float)[:, None]
    return np.sum(0.5 * (F[:, 1:] + F[:, :-1]) * np.diff(u, axis=1), axis=1)


def surrogate_observables(model, X, case="compression") -> dict:
    """All observables of ``case`` for the (n, d) inputs X (physical)."""
    names = list(model.box.names)
    D = X[:, names.index("D")] if "D" in names else np.full(X.shape[0], model.fixed.get("D", 142.71))
    pred = model.predict(X, spread=False, check=False)
    out = {}
    for tag, p in model.protocols.items():
        if p["case"] != case:
            continue
        F, V = pred[(tag, "force")], pred[(tag, "volume_zp")]
        if p["kind"] == "relaxation":
            out.update(relaxation_observables(F, V, model.breakpoints[tag]))
        elif p["kind"] == "cyclic":
            prot = ProtocolSpec(p["kind"], tuple((k, v) for k, v in p["options"])).build(142.71)
            delta = prot(model.times(tag, 142.71))    # delta at the grid points does not depend on D
            out["work_per_cycle"] = cyclic_work(F, delta, D)
    return out
