"""Where do model and data disagree? Residual statistics by protocol, phase and quantity.

Phases follow the protocol's segments: a rising segment is the ramp (relaxation) or the
loading (cycles), a falling one the unloading, a flat one the hold. Per (protocol, phase,
quantity): the RMS residual and the bias, both relative to the quantity's maximum
(percentage points for volumes), and the lag-1 autocorrelation (white noise ~ 0,
a missing effect ~ 1). Per protocol: the dissipated-work ratio model / data of cycles and
the ratio of the half-relaxation times of holds.
"""
from __future__ import annotations

import numpy as np

from oomech.calibration.uncertainty import lag1


def phases(protocol):
    """(name, t0, t1) of every segment."""
    out = []
    n_up = 0
    for (t0, t1, moving), d0, d1 in zip(protocol.segments(), protocol.delta[:-1], protocol.delta[1:]):
        if not moving:
            out.append(("hold", t0, t1))
        elif d1 > d0:
            out.append(("ramp" if protocol.name == "relaxation" else "loading", t0, t1))
            n_up += 1
        else:
            out.append(("unloading", t0, t1))
    return out


def _work(t, F, prot, D):
    u = prot(t) * D
    return float(np.sum(0.5 * (F[1:] + F[:-1]) * np.diff(u)))


def _t50(t, F, t0, t1):
    sel = (t >= t0) & (t <= t1)
    if sel.sum() < 3:
        return float("nan")
    tt, ff = t[sel], F[sel]
    drop = ff[0] - ff[-1]
    if drop <= 0:
        return float("nan")
    k = np.nonzero(ff <= ff[0] - 0.5 * drop)[0]
    return float(tt[k[0]] - tt[0]) if k.size else float("nan")


def localise(targets, preds, protocols) -> dict:
    rows, per = [], {}
    for t, p, prot in zip(targets, preds, protocols):
        entry = {}
        for q, tt, data in (("force", t.time, t.force), ("volume_zp", t.image_time, t.volume_zp)):
            m = np.asarray(p[q])
            scale = np.max(np.abs(data)) if q == "force" else 0.01
            for name, a, b in phases(prot):
                sel = (tt >= a - 1e-9) & (tt <= b + 1e-9) & np.isfinite(m) & np.isfinite(data)
                if sel.sum() < 2:
                    continue
                r = (m[sel] - data[sel]) / scale
                rows.append({"protocol": t.tag, "phase": name, "quantity": q, "n": int(sel.sum()),
                             "rms": float(np.sqrt(np.mean(r ** 2))), "bias": float(np.mean(r)),
                             "lag1": lag1(r) if sel.sum() > 3 else float("nan")})
        F, Fm = t.force, np.asarray(p["force"])
        if any(ph[0] == "unloading" for ph in phases(prot)):
            wd, wm = _work(t.time, F, prot, t.D), _work(t.time, Fm, prot, t.D)
            entry["work_data_pJ"], entry["work_model_pJ"] = wd, wm
            entry["work_ratio"] = wm / wd if wd else float("nan")
        for name, a, b in phases(prot):
            if name == "hold":
                td, tm = _t50(t.time, F, a, b), _t50(t.time, Fm, a, b)
                entry["t50_data_s"], entry["t50_model_s"] = td, tm
                entry["t50_ratio"] = tm / td if td and np.isfinite(td) else float("nan")
        per[t.tag] = entry
    worst = max(rows, key=lambda r: r["rms"]) if rows else None
    return {"rows": rows, "per_protocol": per, "worst": worst}
