"""Import of measured data (CSV) into the measurement schema that ``synth`` writes.

Force file, one row per sample::

    specimen,time_s,force_uN
    0,0.0,0.01
    0,0.1,0.35
    ...

Volume file (optional), one row per image::

    specimen,time_s,volume_zp,volume_op      # relative volumes V/V0
    0,0.0,1.0,1.0
    ...

Specimens may have different lengths; the measurement keeps the common 10 Hz time span
(like the paper's mean curves) and the first ``n`` images all specimens share.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from oomech.errors import InputError


def _read(path, columns):
    import pandas as pd

    path = Path(path)
    if not path.is_file():
        raise InputError(str(path), "file not found")
    try:
        df = pd.read_csv(path, comment="#")
    except Exception as exc:
        raise InputError(str(path), f"not a readable CSV file: {exc}") from None
    df.columns = [c.strip() for c in df.columns]
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise InputError(str(path), f"missing column(s) {missing}; expected {columns}")
    if df[columns].isna().any().any():
        raise InputError(str(path), "empty or non-numeric cells")
    return df


def from_csv(force_csv, volume_csv=None, case="compression", protocol="relaxation", rate_hz=10.0):
    import xarray as xr

    f = _read(force_csv, ["specimen", "time_s", "force_uN"])
    specimens = sorted(f.specimen.unique())
    series = []
    for s in specimens:
        g = f[f.specimen == s].sort_values("time_s")
        t = g.time_s.to_numpy(float)
        if np.any(np.diff(t) <= 0):
            raise InputError(f"{force_csv}: time_s", f"must be strictly increasing within specimen {s}")
        series.append((t, g.force_uN.to_numpy(float)))
    t_end = min(t[-1] for t, _ in series)
    time = np.arange(0.0, t_end + 1e-9, 1.0 / rate_hz)
    F = np.stack([np.interp(time, t, y) for t, y in series])
    data = {"force": (("specimen", "time"), F, {"units": "uN", "long_name": "measured force"}),
            "force_mean": ("time", F.mean(0), {"units": "uN", "long_name": "mean force over specimens"})}
    if volume_csv is not None:
        v = _read(volume_csv, ["specimen", "time_s", "volume_zp", "volume_op"])
        groups = [v[v.specimen == s].sort_values("time_s") for s in specimens]
        if any(len(g) == 0 for g in groups):
            raise InputError(str(volume_csv), "every specimen of the force file needs volume rows")
        ni = min(len(g) for g in groups)
        for name, col in (("volume_zp", "ZP"), ("volume_op", "OP")):
            arr = np.stack([g[name].to_numpy(float)[:ni] for g in groups])
            if np.any(arr <= 0) or np.any(arr > 3):
                raise InputError(f"{volume_csv}: {name}", "relative volumes V/V0 must lie in (0, 3]")
            data[name] = (("specimen", "image"), arr, {"units": "1", "long_name": f"{col} V/V0 from images"})
        data["image_time"] = (("specimen", "image"), np.stack([g.time_s.to_numpy(float)[:ni] for g in groups]),
                              {"units": "s", "long_name": "image times"})
        data["volume_zp_mean"] = ("image", data["volume_zp"][1].mean(0), {"units": "1", "long_name": "mean ZP V/V0"})
    return xr.Dataset(data, coords={"time": ("time", time, {"units": "s", "long_name": "time"}),
                                    "specimen": ("specimen", np.arange(len(specimens)), {"units": "1", "long_name": "specimen"})},
                      attrs={"kind": "measurement", "case": case, "protocol": protocol, "sampling_hz": rate_hz,
                             "source": f"{Path(force_csv).name}" + (f", {Path(volume_csv).name}" if volume_csv else "")})
