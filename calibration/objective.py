"""The calibration error of the paper (Eq. 16) and the goodness of fit.

    e_q = w_q / (n_q max|q_exp|) * sum_k (q_exp,k - q_model,k)^2,   objective = sum_q e_q

over the force samples and the ZP-volume images of the fitted protocols. The default
weight w_q = 1 / max|q_exp| makes every term dimensionless, e_q = mean((dq / max q)^2),
so force (uN) and relative volume weigh alike; weights are options. Least squares sees
the residual vector r with sum(r^2) = objective. R^2 is Kvålseth's (1983) first form,
1 - sum(res^2) / sum((q - mean q)^2), on the mean curves.
"""
from __future__ import annotations

import dataclasses

import numpy as np

QUANTITIES = ("force", "volume_zp")


@dataclasses.dataclass(frozen=True)
class Objective:
    quantities: tuple = QUANTITIES
    weights: tuple = ()               # (quantity, w); default 1 / max|q_exp|

    def weight(self, q, data) -> float:
        w = dict(self.weights)
        return w[q] if q in w else 1.0 / np.max(np.abs(data))

    def residual_blocks(self, target, pred) -> dict:
        """q -> residual vector (sum of squares = e_q) for one target; ``pred`` maps
        quantity -> model values at the target's sample / image times."""
        out = {}
        for q in self.quantities:
            data = _data(target, q)
            ok = np.isfinite(data)
            scale = np.sqrt(self.weight(q, data[ok]) / (ok.sum() * np.max(np.abs(data[ok]))))
            m = np.asarray(pred[q])[..., ok]
            m = np.where(np.isfinite(m), m, 0.0)     # beyond a failed run: counted as no response
            out[q] = scale * (m - data[ok])
        return out

    def residuals(self, targets, preds) -> np.ndarray:
        """Stacked residuals over targets and quantities (last axis)."""
        return np.concatenate([b for t, p in zip(targets, preds) for b in self.residual_blocks(t, p).values()], axis=-1)

    def value(self, targets, preds) -> float:
        r = self.residuals(targets, preds)
        return float(np.sum(r ** 2, axis=-1))


def _data(target, q):
    return {"force": target.force, "volume_zp": target.volume_zp, "volume_op": target.volume_op}[q]


def r_squared(data, model) -> float:
    data, model = np.asarray(data, float), np.asarray(model, float)
    ok = np.isfinite(data) & np.isfinite(model)
    d, m = data[ok], model[ok]
    return float(1.0 - np.sum((d - m) ** 2) / np.sum((d - d.mean()) ** 2))


def fit_quality(targets, preds) -> dict:
    """R^2, NRMSE and max error per target and quantity."""
    out = {}
    for t, p in zip(targets, preds):
        e = {}
        for q in ("force", "volume_zp"):
            d, m = _data(t, q), np.asarray(p[q])
            ok = np.isfinite(d) & np.isfinite(m)
            if ok.sum() < 2:
                continue
            e[f"r2_{q}"] = r_squared(d, m)
            if q == "force":
                e["force_nrmse"] = float(np.sqrt(np.mean((d[ok] - m[ok]) ** 2)) / np.max(np.abs(d[ok])))
                e["force_max_error"] = float(np.max(np.abs(d[ok] - m[ok])) / np.max(np.abs(d[ok])))
            else:
                e[f"{q}_max_error_pp"] = float(100 * np.max(np.abs(d[ok] - m[ok])))
        out[t.tag] = e
    return out
