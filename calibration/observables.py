"""Scalar observables of predicted curves (batched), for screening and reports.

On the protocol-aligned grid: the peak force is the force at the end of the ramp
(breakpoint 1), the relaxed force the force at the end of the hold, xi the ZP volume
overshoot (V_end of ramp - V_end) / V_end, and the dissipated work per cycle the loop
area of F against the approach u = delta D (pJ = uN um).

Under any history of a history surrogate's class (:func:`history_observables`): the peak
and final force, the smallest and the final ZP volume, and the work of the whole history,
the integral of F du (pJ; the loop area where the history returns to its start).
"""
from __future__ import annotations

import numpy as np

from oomech.datasets import inputs
from oomech.datasets.spec import ProtocolSpec
from oomech.errors import InputError
from oomech.fom import protocol as protocol_mod
from oomech.surrogate import history

UNITS = {"peak_force": "uN", "relaxed_force": "uN", "volume_zp_ramp_end": "1", "volume_zp_hold_end": "1",
         "xi": "1", "work_per_cycle": "pJ", "final_force": "uN", "volume_zp_min": "1", "volume_zp_final": "1",
         "work": "pJ"}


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


def history_observables(model, X, case, protocol) -> dict:
    """The observables of a history surrogate (:class:`oomech.surrogate.history.HistoryModel`)
    under ``protocol`` (a Protocol, a named protocol or a two-column file) for the (n, d)
    inputs X (physical, the model's box names): each row's history at its own D (a named
    protocol's rates are in um/s), refused by name where it leaves the model's class."""
    names = list(model.box.names)
    D = X[:, names.index("D")] if "D" in names else np.full(X.shape[0], inputs.defaults(["D"])["D"])
    t_zp = X[:, names.index("t_zp")] if "t_zp" in names else np.full(X.shape[0], inputs.defaults(["t_zp"])["t_zp"])
    ts, dl = [], []
    for Di, ti in zip(D, t_zp):
        prot = protocol if isinstance(protocol, protocol_mod.Protocol) else protocol_mod.named(protocol, float(Di))
        why = model.refusal(case, prot, {"D": float(Di), "t_zp": float(ti)})
        if why:
            raise InputError("protocol", why)
        t = model.grid_times(prot)
        ts.append(t)
        dl.append(prot(t))
    seqs = history.Sequences(model.cases, np.full(X.shape[0], model.cases.index(case)), model.box.to_unit(X),
                             tuple(ts), tuple(dl), tuple(np.zeros((t.size, 3)) for t in ts))
    pred = model.predict(seqs)
    F = [p[:, 0] for p in pred]
    V = [p[:, 1] for p in pred]
    work = [float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(d) * Di)) for f, d, Di in zip(F, dl, D)]
    return {"peak_force": np.array([f.max() for f in F]), "final_force": np.array([f[-1] for f in F]),
            "volume_zp_min": np.array([v.min() for v in V]), "volume_zp_final": np.array([v[-1] for v in V]),
            "work": np.array(work)}
