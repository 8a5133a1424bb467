"""Which experiment would separate two explanations? Among protocols a lab can run (ramp
rates, depths, holds, unloading; compression and indentation), the one where two fitted
models differ most relative to the measurement noise.

The separation of models A and B on a protocol is the noise-weighted distance of their
predictions, D^2 = sum_t ((F_A - F_B) / sigma_F)^2 on the 10 Hz force grid plus
sum_i ((V_A - V_B) / sigma_V)^2 on image volumes every ``image_every`` s: the expected
log-likelihood ratio of one such test between the two models is D^2 / 2.
"""
from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

import numpy as np

from oomech.calibration.uncertainty import VOLUME_SD


@dataclasses.dataclass(frozen=True)
class Experiment:
    """One protocol of the menu: a load case and a piecewise-linear delta(t)."""
    case: str
    label: str
    times: tuple            # s
    delta: tuple            # u / D

    def text(self) -> str:
        """The protocol as a two-column file (time s, delta), as ``oomech`` reads it."""
        return "".join(f"{t:g} {d:g}\n" for t, d in zip(self.times, self.delta))


def _ramp(depth, rate, D, hold):
    t = depth * D / rate
    return ((0.0, t, t + hold) if hold else (0.0, t)), ((0.0, depth, depth) if hold else (0.0, depth))


def menu(D: float) -> list:
    """Protocols a lab can run on a specimen of diameter D (um), each at most about a
    minute (what the FOM runs cheaply): fast and slow ramps, a deep ramp, holds and a
    loading-unloading cycle, in compression and in indentation."""
    out = []
    for case in ("compression", "indentation"):
        for label, depth, rate, hold in (("fast ramp to 0.4, 30 s hold", 0.4, 5.0, 30.0),
                                         ("slow ramp to 0.3", 0.3, 1.0, 0.0),
                                         ("fast ramp to 0.6, 30 s hold", 0.6, 5.0, 30.0)):
            t, d = _ramp(depth, rate, D, hold)
            out.append(Experiment(case, label, t, d))
        leg = 0.5 * D / 2.0
        out.append(Experiment(case, "load to 0.5 and unload at 2 um/s", (0.0, leg, 2 * leg), (0.0, 0.5, 0.0)))
    return out


def propose(fom, like, models: dict, noise_uN: float, experiments=None, image_every: float = 5.0) -> dict:
    """Rank the ``experiments`` (default :func:`menu`) by how well they separate the two
    ``models`` ({name: parameter values}); ``like``: a target whose geometry and imaging
    the runs take (:class:`oomech.calibration.targets.Target`); ``fom``: the workflow's
    counted FOM (``batch([(target, values)])``). Returns the best experiment and the table."""
    (na, va), (nb, vb) = list(models.items())[:2]
    exps = list(experiments or menu(float(like.D)))
    sigma = max(float(noise_uN), 1e-6)
    with tempfile.TemporaryDirectory(prefix="oomech-proposal-") as tmp:
        targets = []
        for i, e in enumerate(exps):
            path = Path(tmp) / f"p{i}.txt"
            path.write_text(e.text())
            n = int(np.floor(e.times[-1] * 10.0)) + 1
            tt = np.arange(n) / 10.0
            ti = np.arange(0.0, e.times[-1] + 1e-9, image_every)
            targets.append(dataclasses.replace(like, case=e.case, protocol=str(path), time=tt, force=np.zeros(n),
                                               image_time=ti, volume_zp=np.zeros(ti.size),
                                               volume_op=np.zeros(ti.size), force_specimens=None,
                                               volume_zp_specimens=None, specimen_labels=()))
        runs = fom.batch([(t, v) for t in targets for v in (va, vb)])
    rows = []
    for i, e in enumerate(exps):
        a, b = runs[2 * i], runs[2 * i + 1]
        dF = np.asarray(a["force"]) - np.asarray(b["force"])
        dV = np.asarray(a["volume_zp"]) - np.asarray(b["volume_zp"])
        ok_f, ok_v = np.isfinite(dF), np.isfinite(dV)
        d2 = float(np.sum((dF[ok_f] / sigma) ** 2) + np.sum((dV[ok_v] / VOLUME_SD) ** 2))
        rows.append({"case": e.case, "protocol": e.label, "breakpoints": [list(e.times), list(e.delta)],
                     "separation": float(np.sqrt(d2)),
                     "max_force_difference_uN": float(np.max(np.abs(dF[ok_f]))) if ok_f.any() else float("nan"),
                     "max_volume_difference_pp": float(100 * np.max(np.abs(dV[ok_v]))) if ok_v.any() else float("nan"),
                     "complete": bool(ok_f.all())})
    rows.sort(key=lambda r: -r["separation"])
    return {"models": [na, nb], "noise_uN": sigma, "volume_sd": VOLUME_SD, "best": rows[0] if rows else None,
            "table": rows}
