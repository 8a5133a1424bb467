"""What is fitted: the mean curves of a measurement (the paper fitted mean curves, Fig. 6).

A :class:`Target` holds one protocol's mean force at its sample times and mean ZP (and
OP) volume at the image times, with the specimens' mean geometry, at which the models
are evaluated.
"""
from __future__ import annotations

import dataclasses
import logging
import warnings
from pathlib import Path

import numpy as np
import xarray as xr

from oomech.datasets.measurements import FORCE_LIMIT_UN, VOLUME_RANGE
from oomech.datasets.spec import GEOMETRY
from oomech.errors import InputError
from oomech.fom import protocol as protocol_mod
from oomech.io import probe_netcdf


@dataclasses.dataclass(frozen=True)
class Target:
    case: str
    protocol: str
    time: np.ndarray          # (n,) s
    force: np.ndarray         # (n,) uN
    image_time: np.ndarray    # (m,) s
    volume_zp: np.ndarray     # (m,) V/V0
    volume_op: np.ndarray     # (m,) V/V0
    D: float                  # um, mean of the specimens
    t_zp: float
    #: pixel size of the images the volumes were measured on (None: volumes are exact)
    pixel_um: float | None = None
    #: each specimen's force at :attr:`time` and ZP volume at :attr:`image_time` (rows;
    #: NaN where a specimen has no value), whose scatter about the mean is the mean
    #: curve's own sampling error (uncertainty.specimen_spread); None for a single curve
    force_specimens: np.ndarray | None = None
    volume_zp_specimens: np.ndarray | None = None
    specimen_labels: tuple = ()

    @property
    def tag(self) -> str:
        """``<case>_<protocol>``: the protocol's name, or its file's name without the folder
        and suffix (``compression_ramp_hold`` for ``.../ramp_hold.txt``)."""
        return f"{self.case}_{Path(self.protocol).stem}"

    def delta(self):
        """Global strain delta(t) = u/D at :attr:`time` from the named protocol (or its
        file), for force-vs-delta plots; None when the protocol cannot be resolved."""
        try:
            return np.asarray(protocol_mod.named(self.protocol, self.D)(self.time), dtype=float)
        except (OSError, ValueError, InputError):
            return None


def check_plausible(ds) -> None:
    """Refuse a measurement whose numbers cannot be one: non-finite or negative times,
    |force| above ``datasets.measurements.FORCE_LIMIT_UN``, volumes outside its ``VOLUME_RANGE``,
    geometry outside the FOM's range (InputError naming ``data: <variable>``)."""
    t = np.asarray(ds.time.values, float)
    if not np.all(np.isfinite(t)) or np.any(t < 0):
        raise InputError("data: time", "times must be finite and >= 0 s")
    for v in ("force", "force_mean"):
        if v not in ds:
            continue
        F = np.asarray(ds[v].values, float)
        big = np.abs(F) > FORCE_LIMIT_UN          # inf included; NaN marks a missing sample
        if np.any(big):
            raise InputError(f"data: {v}", f"{F[big].flat[0]:.4g} uN is not a plausible oocyte force (|F| <= "
                                           f"{FORCE_LIMIT_UN:g} uN; a unit or corrupted number?)")
    for v in ("volume_zp", "volume_op"):
        if v in ds:
            x = np.asarray(ds[v].values, float)
            lo, hi = VOLUME_RANGE
            bad = np.isinf(x) | (x <= lo) | (x > hi)
            if np.any(bad):
                raise InputError(f"data: {v}", f"relative volumes V/V0 must lie in ({lo:g}, {hi:g}], got "
                                               f"{x[bad].flat[0]:.4g}")
    for v, key in (("D", "D"), ("t_zp", "t_zp")):
        x = np.asarray(ds[v].values, float)
        lo, hi = GEOMETRY[key]
        if not np.all(np.isfinite(x)) or np.any(x < lo) or np.any(x > hi):
            raise InputError(f"data: {v}", f"allowed range is [{lo:g}, {hi:g}] um")
    ti = np.asarray(ds.image_time.values, float)
    if np.any(np.isinf(ti)) or np.any(ti < 0):
        raise InputError("data: image_time", "image times must be finite and >= 0 s")


def from_measurement(ds) -> Target:
    """Mean curves of a measurement Dataset (``oomech synth`` or the CSV import)."""
    for v in ("force", "volume_zp", "image_time", "D", "t_zp"):
        if v not in ds:
            raise InputError("data", f"variable {v!r} missing: not a measurement file (see oomech synth)")
    for a in ("case", "protocol"):
        if a not in ds.attrs:
            raise InputError("data", f"attribute {a!r} missing: not a measurement file")
    check_plausible(ds)
    F = ds["force_mean"].values if "force_mean" in ds else np.nanmean(ds.force.values, axis=0)
    ti_all = np.atleast_2d(ds.image_time.values).astype(float)
    Vz_all = np.atleast_2d(ds.volume_zp.values).astype(float)
    Vo_all = np.atleast_2d(ds.volume_op.values).astype(float) if "volume_op" in ds else np.full_like(Vz_all, np.nan)
    ti, Vz, Vo, Vz_k = mean_images(ti_all, Vz_all, Vo_all, per_specimen=True)
    t = ds.time.values.astype(float)
    ok = np.isfinite(F)
    if ok.sum() < 2:
        raise InputError("data", "fewer than two finite force samples")
    F_k, labels = None, ()
    if "specimen" in ds["force"].dims and ds.sizes["specimen"] >= 2:
        F_k = np.atleast_2d(ds.force.values).astype(float)[:, ok]
        names = str(ds.attrs.get("specimen_labels", "")).split(", ")
        labels = tuple(names) if len(names) == F_k.shape[0] else tuple(str(k) for k in range(F_k.shape[0]))
        if Vz_k.shape[0] != F_k.shape[0]:
            Vz_k = np.full((F_k.shape[0], ti.size), np.nan)
    return Target(str(ds.attrs["case"]), str(ds.attrs["protocol"]), t[ok], F[ok].astype(float), ti.astype(float),
                  Vz.astype(float), Vo.astype(float), float(np.mean(ds.D.values)), float(np.mean(ds.t_zp.values)),
                  float(ds.attrs["pixel_um"]) if "pixel_um" in ds.attrs else None,
                  F_k, None if F_k is None else Vz_k, labels)


def mean_images(ti, Vz, Vo, per_specimen: bool = False):
    """Mean image curves of specimens imaged at (possibly) different times, padded with
    NaN: where all specimens share the times, the plain mean; otherwise each specimen's
    volumes interpolated linearly onto the times of the specimen with the most images,
    within its own imaged span, then averaged. Times without any value are dropped.
    With ``per_specimen`` also each specimen's ZP volumes at the returned times (rows)."""
    ti, Vz, Vo = (np.atleast_2d(np.asarray(a, float)) for a in (ti, Vz, Vo))
    if ti.shape[1] == 0:
        empty = (np.zeros(0), np.zeros(0), np.zeros(0))
        return empty + (np.zeros((ti.shape[0], 0)),) if per_specimen else empty
    same = np.allclose(np.nan_to_num(ti, nan=-1.0), np.nan_to_num(ti[:1], nan=-1.0), rtol=0, atol=1e-9)
    if same:
        ref = ti[0]
        on = [Vz, Vo]
    else:
        ref = ti[int(np.argmax(np.isfinite(ti).sum(axis=1)))]
        ref = ref[np.isfinite(ref)]

        def onto(V):
            out = np.full((ti.shape[0], ref.size), np.nan)
            for k in range(ti.shape[0]):
                ok = np.isfinite(ti[k]) & np.isfinite(V[k])
                if ok.sum() >= 2:
                    inside = (ref >= ti[k][ok].min() - 1e-9) & (ref <= ti[k][ok].max() + 1e-9)
                    out[k, inside] = np.interp(ref[inside], ti[k][ok], V[k][ok])
                elif ok.sum() == 1:
                    out[k, np.isclose(ref, ti[k][ok][0], atol=1e-9)] = V[k][ok][0]
            return out
        on = [onto(Vz), onto(Vo)]
    with warnings.catch_warnings():          # an all-NaN column (no image there) is dropped below
        warnings.simplefilter("ignore", RuntimeWarning)
        mz, mo = (np.nanmean(a, axis=0) for a in on)
    keep = np.isfinite(ref) & np.isfinite(mz)
    if per_specimen:
        return ref[keep], mz[keep], mo[keep], on[0][:, keep]
    return ref[keep], mz[keep], mo[keep]


def specimens(ds) -> list:
    """One :class:`Target` per specimen of a measurement Dataset, each at its own geometry
    and image times (for per-specimen calibration, :mod:`population`); specimens with
    fewer than two finite force samples are left out, with their index logged."""
    for v in ("force", "volume_zp", "image_time", "D", "t_zp"):
        if v not in ds:
            raise InputError("data", f"variable {v!r} missing: not a measurement file (see oomech synth)")
    if "specimen" not in ds["force"].dims:
        raise InputError("data", "force has no 'specimen' dimension: per-specimen curves are needed")
    check_plausible(ds)
    t = ds.time.values.astype(float)
    F = np.atleast_2d(ds.force.values)
    Vz, ti = np.atleast_2d(ds.volume_zp.values), np.atleast_2d(ds.image_time.values)
    Vo = np.atleast_2d(ds.volume_op.values) if "volume_op" in ds else np.full_like(Vz, np.nan)
    D, tz = np.atleast_1d(ds.D.values), np.atleast_1d(ds.t_zp.values)
    pixel = float(ds.attrs["pixel_um"]) if "pixel_um" in ds.attrs else None
    out = []
    for k in range(F.shape[0]):
        ok = np.isfinite(F[k])
        if ok.sum() < 2:
            logging.getLogger(__name__).warning("specimen %d: fewer than two finite force samples, left out", k)
            continue
        im = np.isfinite(ti[k]) & np.isfinite(Vz[k])          # images of this specimen (NaN: padding)
        out.append(Target(str(ds.attrs["case"]), str(ds.attrs["protocol"]), t[ok], F[k, ok].astype(float),
                          ti[k, im].astype(float), Vz[k, im].astype(float), Vo[k, im].astype(float), float(D[k]),
                          float(tz[k]), pixel))
    return out


def _read(path, convert):
    path = Path(path)
    if not path.is_file():
        raise InputError("data", f"file not found: {path}")
    probe_netcdf(path, "data")
    try:
        with xr.open_dataset(path) as ds:
            return convert(ds.load())
    except (OSError, ValueError, KeyError, TypeError, AttributeError, IndexError, RuntimeError) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError("data", f"{path} is not a readable netCDF measurement: {type(exc).__name__}: {exc}") \
            from None


def load(path) -> Target:
    """The mean-curve target of a measurement file."""
    return _read(path, from_measurement)


def load_specimens(path) -> list:
    """One target per specimen of a measurement file (:func:`specimens`)."""
    return _read(path, specimens)
