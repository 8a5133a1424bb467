"""Two campaigns of the same samples side by side: how much their curves differ.

For a change of the FOM's discretisation (mesh level, time integration) with the design
unchanged, the per-sample differences say how far a campaign, and every model trained on
it, sits from the other. Pure data: campaigns in, an :class:`xarray.Dataset` out.
"""
from __future__ import annotations

import json

import numpy as np
import xarray as xr

from oomech.errors import InputError


def compare(a, b, rtol: float = 1e-9):
    """Per sample and (case, protocol) of both campaigns, where both runs are "ok":
    max |F_a - F_b| over the peak |F_b| (1), the RMS of F_a - F_b (uN) and
    max |V_ZP,a - V_ZP,b| (percentage points), on the common valid points of the shared
    output grid. The samples must be the same points (parameters and geometry equal to
    ``rtol``); campaigns of different designs are refused."""
    if a.sizes["sample"] == 0 or b.sizes["sample"] == 0:
        raise InputError("campaign", "has no samples")
    n = min(a.sizes["sample"], b.sizes["sample"])
    names = sorted(v for v in a.data_vars if v.startswith("param_"))
    if names != sorted(v for v in b.data_vars if v.startswith("param_")):
        raise InputError("campaign", "the two campaigns vary different parameters")
    for v in names:
        x, y = a[v].values[:n], b[v].values[:n]
        if not np.allclose(x, y, rtol=rtol, atol=0.0):
            raise InputError("campaign", f"the two campaigns have different samples ({v} differs): "
                                         "compare campaigns of one design")
    tags = [f"{c}_{p}" for c in json.loads(a.attrs["cases"]) for p in json.loads(a.attrs["protocols"])]
    shared = [t for t in tags if f"force_{t}" in b]
    if not shared:
        raise InputError("campaign", "the two campaigns share no (case, protocol)")
    out = {}
    for tag in shared:
        ok = (a[f"status_{tag}"].values[:n] == "ok") & (b[f"status_{tag}"].values[:n] == "ok")
        fmax, frms, vmax = (np.full(n, np.nan) for _ in range(3))
        for i in np.nonzero(ok)[0]:
            m = int(min(a[f"length_{tag}"].values[i], b[f"length_{tag}"].values[i]))
            ta, tb = a[f"time_{tag}"].values[i, :m], b[f"time_{tag}"].values[i, :m]
            if m == 0 or not np.allclose(ta, tb, rtol=1e-6, atol=1e-9):
                continue
            Fa, Fb = a[f"force_{tag}"].values[i, :m], b[f"force_{tag}"].values[i, :m]
            Va, Vb = a[f"volume_zp_{tag}"].values[i, :m], b[f"volume_zp_{tag}"].values[i, :m]
            dF = Fa - Fb
            fmax[i] = np.max(np.abs(dF)) / max(np.max(np.abs(Fb)), 1e-300)
            frms[i] = np.sqrt(np.mean(dF ** 2))
            vmax[i] = 100.0 * np.max(np.abs(Va - Vb))
        out[f"force_error_max_{tag}"] = ("sample", fmax, {"units": "1", "long_name": f"max |dF| / peak |F_b|, {tag}"})
        out[f"force_error_rms_{tag}"] = ("sample", frms, {"units": "uN", "long_name": f"RMS of F_a - F_b, {tag}"})
        out[f"volume_zp_error_max_{tag}"] = ("sample", vmax, {"units": "pp", "long_name": f"max |dV_ZP|, {tag}"})
    return xr.Dataset(out, coords={"sample": ("sample", np.arange(n), {"units": "1", "long_name": "sample index"})},
                      attrs={"campaign_a": a.attrs.get("name", ""), "campaign_b": b.attrs.get("name", ""),
                             "spec_hash_a": a.attrs.get("spec_hash", ""), "spec_hash_b": b.attrs.get("spec_hash", "")})


def summary(cmp) -> dict:
    """Per (case, protocol): samples compared, and the median and max of each measure."""
    res = {}
    for v in cmp.data_vars:
        if not v.startswith("force_error_max_"):
            continue
        tag = v[len("force_error_max_"):]
        row = {"samples": int(np.sum(np.isfinite(cmp[v].values)))}
        for key in ("force_error_max", "force_error_rms", "volume_zp_error_max"):
            x = cmp[f"{key}_{tag}"].values
            x = x[np.isfinite(x)]
            row[f"{key}_median"] = float(np.median(x)) if x.size else float("nan")
            row[f"{key}_max"] = float(np.max(x)) if x.size else float("nan")
        res[tag] = row
    return res
