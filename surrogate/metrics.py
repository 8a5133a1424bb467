"""Accuracy of predicted curves against reference curves (held-out FOM runs or data).

Per sample: force NRMSE = RMS(F_pred - F_ref) / max|F_ref| and force max error =
max|F_pred - F_ref| / max|F_ref| over the points of the curve; volume max error in
percentage points = 100 max|V_pred - V_ref| (V as V/V0). Reported as mean and max over
samples.
"""
from __future__ import annotations

import numpy as np


def curve_errors(pred, ref, quantity: str) -> np.ndarray:
    """Per-sample error of (n, points) curves: relative for force, percentage points for volumes."""
    pred, ref = np.atleast_2d(pred), np.atleast_2d(ref)
    d = pred - ref
    if quantity == "force":
        return np.max(np.abs(d), axis=1) / np.max(np.abs(ref), axis=1)
    return 100.0 * np.max(np.abs(d), axis=1)


def sample_max_errors(pred_blocks: dict, ref_blocks: dict, quantity: str) -> np.ndarray:
    """(n,) per sample: the largest :func:`curve_errors` of ``quantity`` over its blocks
    (every protocol's curve), e.g. a sample's worst ZP volume error in pp."""
    keys = [k for k in ref_blocks if k[1] == quantity]
    if not keys:
        raise ValueError(f"no block of {quantity!r}")
    return np.max([curve_errors(pred_blocks[k], ref_blocks[k], quantity) for k in keys], axis=0)


def force_nrmse(pred, ref) -> np.ndarray:
    pred, ref = np.atleast_2d(pred), np.atleast_2d(ref)
    return np.sqrt(np.mean((pred - ref) ** 2, axis=1)) / np.max(np.abs(ref), axis=1)


def summary(pred_blocks: dict, ref_blocks: dict) -> dict:
    """Metrics per block (tag, quantity) and overall, as plain floats for JSON."""
    out, per_tag = {}, {}
    for key, ref in ref_blocks.items():
        tag, q = key
        pred = pred_blocks[key]
        e = {}
        if q == "force":
            nr = force_nrmse(pred, ref)
            mx = curve_errors(pred, ref, q)
            e = {"force_nrmse_mean": float(nr.mean()), "force_nrmse_max": float(nr.max()),
                 "force_max_error_mean": float(mx.mean()), "force_max_error_max": float(mx.max())}
        else:
            pp = curve_errors(pred, ref, q)
            e = {f"{q}_max_error_pp_mean": float(pp.mean()), f"{q}_max_error_pp_max": float(pp.max())}
        per_tag.setdefault(tag, {}).update(e)
    out["per_protocol"] = per_tag

    def worst(k):          # nan where no block has the quantity (a volumes-only model)
        return float(max((v[k] for v in per_tag.values() if k in v), default=np.nan))
    nr = [v["force_nrmse_mean"] for v in per_tag.values() if "force_nrmse_mean" in v]
    out["force_nrmse"] = float(np.mean(nr)) if nr else float("nan")
    out["force_nrmse_worst_protocol"] = worst("force_nrmse_mean")
    out["force_max_error"] = worst("force_max_error_max")
    out["volume_zp_max_error_pp"] = worst("volume_zp_max_error_pp_max")
    out["volume_op_max_error_pp"] = worst("volume_op_max_error_pp_max")
    return out


def spread_calibration(pred_blocks: dict, ref_blocks: dict, floor: float = 1e-12) -> dict:
    """How well the ensemble spread predicts the error, per quantity: the RMS of the
    z-scores (error / spread) over every point of every curve (1 for a calibrated spread,
    above 1 where the spread is too small), the fraction of points with |z| < 2 (0.954 for
    Gaussian errors of that spread) and the median over curves of RMS error / RMS spread.
    ``pred_blocks`` holds the mean under (tag, q) and the spread under (tag, q, "std")."""
    out = {}
    for q in sorted({k[1] for k in ref_blocks}):
        z, ratio = [], []
        for key, ref in ref_blocks.items():
            if key[1] != q:
                continue
            e = np.atleast_2d(pred_blocks[key]) - np.atleast_2d(ref)
            sd = np.atleast_2d(pred_blocks[key + ("std",)])
            z.append((e / np.maximum(sd, floor)).ravel())
            ratio.append(np.sqrt(np.mean(e ** 2, axis=1)) / np.maximum(np.sqrt(np.mean(sd ** 2, axis=1)), floor))
        z, ratio = np.concatenate(z), np.concatenate(ratio)
        out[q] = {"rms_z": float(np.sqrt(np.mean(z ** 2))), "within_2_spreads": float(np.mean(np.abs(z) < 2.0)),
                  "median_error_to_spread": float(np.median(ratio))}
    return out
