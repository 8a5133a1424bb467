"""Import of a lab's measured files (CSV) into the measurement schema that ``synth``
writes (``oomech import``).

Force file, one row per sample; the header names each column's unit::

    specimen,time_ms,force_mN,temperature_C      # extra columns are ignored
    A1,0,0.00012,21.3
    ...

Specimens file, one row per specimen (geometry in um; ``t0_s``, optional: the start of
the loading on the force file's clock, where it is known)::

    specimen,D_um,t_zp_um
    A1,141.2,14.1

Volumes file (optional), one row per image, relative volumes V/V0 on the force file's
clock::

    specimen,time_s,volume_zp,volume_op
    A1,0.0,1.0,1.0

Each specimen's record is shifted so that its loading starts at t = 0 (``datasets.trigger``
finds the start, or it is given) and its force baseline is subtracted; every specimen is
resampled to one 10 Hz grid over the span all of them cover (sampling rates may differ),
within the protocol's duration. Images keep their own times (shifted alike; one up to
:data:`IMAGE_LEAD_S` before the start counts as taken at it), padded with NaN where a
specimen has fewer.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import xarray as xr

from oomech.datasets import csvtable, trigger
from oomech.datasets.spec import GEOMETRY
from oomech.errors import InputError
from oomech.fom import protocol as protocol_mod

#: largest plausible |force| of one oocyte test, uN: fifty times the largest converged peak
#: of the reference campaigns (189 uN, compression relaxation at delta 0.65, stiff corner
#: of the box); a larger value is a unit or bit error in the file, not a measurement
FORCE_LIMIT_UN = 1.0e4
#: plausible relative volumes V/V0 (a ZP or ooplasm that triples or vanishes is not imaged)
VOLUME_RANGE = (0.0, 3.0)
CASES = ("compression", "indentation")
#: images up to this long before the detected start are kept, at t = 0: the cell is not yet
#: loaded there, and the detected start is late by a fraction of a second (datasets.trigger)
IMAGE_LEAD_S = 1.0


def _by_specimen(table, names, t, what):
    """specimen label -> row indices in time order (times strictly increasing)."""
    out = {}
    for i, s in enumerate(names):
        out.setdefault(s, []).append(i)
    for s, rows in out.items():
        rows = np.asarray(rows)
        bad = np.flatnonzero(np.diff(t[rows]) <= 0)
        if bad.size:
            r = rows[bad[0] + 1]
            raise InputError(table.where(int(r), what), f"times must increase strictly within specimen {s!r}, got "
                                                       f"{table.columns[what][r]} after {table.columns[what][rows[bad[0]]]}")
        out[s] = rows
    return out


def read_specimens(path) -> dict:
    """specimen label -> (D um, t_zp um, t0 s or None)."""
    tb = csvtable.read(path)
    names = csvtable.labels(tb)
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise InputError(tb.where(names.index(dup, names.index(dup) + 1), "specimen"), f"specimen {dup!r} listed twice")
    geo = {}
    for q, key in (("D", "D"), ("t_zp", "t_zp")):
        h, f = csvtable.quantity_column(tb, q, "length")
        lo, hi = GEOMETRY[key]
        geo[q] = csvtable.numbers(tb, h, f, lo, hi, f"a {q} in [{lo:g}, {hi:g}] um")
    h0, f0 = csvtable.quantity_column(tb, "t0", "time", required=False)
    t0 = csvtable.numbers(tb, h0, f0, what="a start time, s") if h0 else [None] * len(names)
    return {n: (float(geo["D"][i]), float(geo["t_zp"][i]), None if t0[i] is None else float(t0[i]))
            for i, n in enumerate(names)}


def import_csv(force_csv, specimens_csv, volume_csv=None, case="compression", protocol="relaxation",
               t0="auto", baseline=True, rate_hz=10.0, pixel_um=None):
    """A measurement Dataset from a lab's CSV files (see the module docstring).

    ``protocol``: "relaxation", "cyclic" (the paper's, at each specimen's D) or a
    protocol file; ``t0``: "auto" (detected, unless the specimens file gives ``t0_s``)
    or a start time in s for every specimen; ``baseline``: subtract the force offset
    before the start."""
    if case not in CASES:
        raise InputError("--case", f"must be one of {', '.join(CASES)}, got {case!r}")
    if not (isinstance(rate_hz, (int, float)) and 0.1 <= rate_hz <= 1000):
        raise InputError("--rate", f"allowed range is [0.1, 1000] Hz, got {rate_hz!r}")
    if pixel_um is not None and not (0.01 <= pixel_um <= 10.0):
        raise InputError("--pixel", f"allowed range is [0.01, 10] um, got {pixel_um!r}")
    if t0 != "auto" and not (isinstance(t0, (int, float)) and math.isfinite(t0) and t0 >= 0):
        raise InputError("--t0", f"must be 'auto' or a time >= 0 s, got {t0!r}")
    geometry = read_specimens(specimens_csv)
    tb = csvtable.read(force_csv)
    names = csvtable.labels(tb)
    ht, ft = csvtable.quantity_column(tb, "time")
    hf, ff = csvtable.quantity_column(tb, "force")
    t = csvtable.numbers(tb, ht, ft, 0.0, math.inf, "a finite time >= 0")
    F = csvtable.numbers(tb, hf, ff, -FORCE_LIMIT_UN, FORCE_LIMIT_UN,
                         f"a plausible force, |F| <= {FORCE_LIMIT_UN:g} uN after conversion")
    rows = _by_specimen(tb, names, t, ht)
    missing = [s for s in rows if s not in geometry]
    if missing:
        raise InputError(str(specimens_csv), f"specimen {missing[0]!r} of {force_csv} has no row (D_um, t_zp_um)")
    specimens = list(rows)
    records, starts = [], []
    for s in specimens:
        r = rows[s]
        if r.size < 4:
            raise InputError(str(force_csv), f"specimen {s!r} has {r.size} force samples; at least 4 are needed")
        ts, Fs = t[r], F[r]
        st = trigger.detect(ts, Fs)
        given = geometry[s][2] if t0 == "auto" else float(t0)
        if given is not None:
            j = int(np.searchsorted(ts, given, side="right")) - 1
            pre = Fs[: max(j, 0) + 1]
            st = trigger.Start(given, float(np.median(pre)) if pre.size >= 3 else 0.0, st.noise, max(j, 0))
        starts.append(st)
        keep = ts >= st.time
        records.append((ts[keep] - st.time, Fs[keep] - (st.baseline if baseline else 0.0)))
    protocols = [protocol_mod.named(protocol, geometry[s][0]) for s in specimens]
    t_end = min(min(tr[-1] for tr, _ in records), min(p.duration for p in protocols))
    if t_end <= 0:
        raise InputError(str(force_csv), "no force samples after the start of the loading")
    time = np.arange(0.0, t_end + 1e-9, 1.0 / rate_hz)
    Fm = np.stack([np.interp(time, tr, Fr) for tr, Fr in records])
    n = len(specimens)
    D = np.array([geometry[s][0] for s in specimens])
    tz = np.array([geometry[s][1] for s in specimens])
    data = {"force": (("specimen", "time"), Fm, {"units": "uN", "long_name": "measured force"}),
            "force_mean": ("time", Fm.mean(0), {"units": "uN", "long_name": "mean force over specimens"}),
            "D": ("specimen", D, {"units": "um", "long_name": "outer diameter"}),
            "t_zp": ("specimen", tz, {"units": "um", "long_name": "zona thickness"}),
            "trigger_time": ("specimen", np.array([s.time for s in starts]),
                             {"units": "s", "long_name": "start of the loading on the file's clock"}),
            "force_baseline": ("specimen", np.array([s.baseline if baseline else 0.0 for s in starts]),
                               {"units": "uN", "long_name": "force offset subtracted"}),
            "force_noise_sd": ("specimen", np.array([s.noise for s in starts]),
                               {"units": "uN", "long_name": "sensor noise estimated from the record"})}
    if volume_csv is not None:
        data |= _volumes(volume_csv, specimens, starts, t_end)
    else:
        data |= {"image_time": (("specimen", "image"), np.zeros((n, 0)), {"units": "s", "long_name": "image times"}),
                 "volume_zp": (("specimen", "image"), np.zeros((n, 0)), {"units": "1", "long_name": "ZP V/V0"})}
    attrs = {"kind": "measurement", "case": case, "protocol": str(protocol), "sampling_hz": float(rate_hz),
             "source": ", ".join(Path(p).name for p in (force_csv, specimens_csv, volume_csv) if p is not None),
             "specimen_labels": ", ".join(specimens), "baseline_subtracted": int(bool(baseline)),
             "trigger": "given" if t0 != "auto" else "detected unless t0_s given (datasets.trigger)"}
    if pixel_um is not None:
        attrs["pixel_um"] = float(pixel_um)
    return xr.Dataset(data, coords={"time": ("time", time, {"units": "s", "long_name": "time"}),
                                    "specimen": ("specimen", np.arange(n), {"units": "1", "long_name": "specimen"})},
                      attrs=attrs)


def _volumes(path, specimens, starts, t_end) -> dict:
    tb = csvtable.read(path)
    names = csvtable.labels(tb)
    ht, ft = csvtable.quantity_column(tb, "time")
    t = csvtable.numbers(tb, ht, ft, 0.0, math.inf, "a finite time >= 0")
    lo, hi = VOLUME_RANGE
    vols = {}
    for q in ("volume_zp", "volume_op"):
        if q in tb.columns:
            vols[q] = csvtable.numbers(tb, q, 1.0, np.nextafter(lo, 1.0), hi, f"a relative volume V/V0 in ({lo:g}, {hi:g}]")
    if "volume_zp" not in vols:
        raise InputError(str(path), "missing column volume_zp (relative ZP volume V/V0)")
    rows = _by_specimen(tb, names, t, ht)
    unknown = [s for s in rows if s not in specimens]
    if unknown:
        raise InputError(str(path), f"specimen {unknown[0]!r} is not in the force file")
    per = []
    for s, st in zip(specimens, starts):
        r = rows.get(s, np.zeros(0, int))
        ts = t[r] - st.time
        keep = (ts >= -IMAGE_LEAD_S) & (ts <= t_end + 1e-9)
        per.append((np.maximum(ts[keep], 0.0), {q: v[r][keep] for q, v in vols.items()}))
    m = max(len(ti) for ti, _ in per)
    if m == 0:
        raise InputError(str(path), "no image within the force records' span")
    pad = lambda a: np.concatenate([a, np.full(m - a.size, np.nan)])       # noqa: E731
    out = {"image_time": (("specimen", "image"), np.stack([pad(ti) for ti, _ in per]),
                          {"units": "s", "long_name": "image times (NaN: no image)"})}
    for q, col in (("volume_zp", "ZP"), ("volume_op", "OP")):
        if q in vols:
            out[q] = (("specimen", "image"), np.stack([pad(v[q]) for _, v in per]),
                      {"units": "1", "long_name": f"{col} V/V0 from images (NaN: no image)"})
    return out
