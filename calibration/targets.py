"""What is fitted: the mean curves of a measurement (the paper fitted mean curves, Fig. 6).

A :class:`Target` holds one protocol's mean force at its sample times and mean ZP (and
OP) volume at the image times, with the specimens' mean geometry, at which the models
are evaluated.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from oomech.errors import InputError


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

    @property
    def tag(self) -> str:
        return f"{self.case}_{self.protocol}"

    def delta(self):
        """Global strain delta(t) = u/D at :attr:`time` from the named protocol (or its
        file), for force-vs-delta plots; None when the protocol cannot be resolved."""
        from oomech.fom import protocol as protocol_mod

        try:
            return np.asarray(protocol_mod.named(self.protocol, self.D)(self.time), dtype=float)
        except (OSError, ValueError, InputError):
            return None


def from_measurement(ds) -> Target:
    """Mean curves of a measurement Dataset (``oomech synth`` or the CSV import)."""
    for v in ("force", "volume_zp", "image_time", "D", "t_zp"):
        if v not in ds:
            raise InputError("data", f"variable {v!r} missing: not a measurement file (see oomech synth)")
    for a in ("case", "protocol"):
        if a not in ds.attrs:
            raise InputError("data", f"attribute {a!r} missing: not a measurement file")
    F = ds["force_mean"].values if "force_mean" in ds else np.nanmean(ds.force.values, axis=0)
    Vz = ds["volume_zp_mean"].values if "volume_zp_mean" in ds else np.nanmean(ds.volume_zp.values, axis=0)
    Vo = np.nanmean(ds.volume_op.values, axis=0) if "volume_op" in ds else np.full_like(Vz, np.nan)
    ti = np.nanmean(ds.image_time.values, axis=0)
    t = ds.time.values.astype(float)
    ok = np.isfinite(F)
    if ok.sum() < 2:
        raise InputError("data", "fewer than two finite force samples")
    return Target(str(ds.attrs["case"]), str(ds.attrs["protocol"]), t[ok], F[ok].astype(float), ti.astype(float),
                  Vz.astype(float), Vo.astype(float), float(np.mean(ds.D.values)), float(np.mean(ds.t_zp.values)),
                  float(ds.attrs["pixel_um"]) if "pixel_um" in ds.attrs else None)


def specimens(ds) -> list:
    """One :class:`Target` per specimen of a measurement Dataset, each at its own geometry
    and image times (for per-specimen calibration, :mod:`population`); specimens with
    fewer than two finite force samples are left out, with their index logged."""
    import logging

    for v in ("force", "volume_zp", "image_time", "D", "t_zp"):
        if v not in ds:
            raise InputError("data", f"variable {v!r} missing: not a measurement file (see oomech synth)")
    if "specimen" not in ds["force"].dims:
        raise InputError("data", "force has no 'specimen' dimension: per-specimen curves are needed")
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
        out.append(Target(str(ds.attrs["case"]), str(ds.attrs["protocol"]), t[ok], F[k, ok].astype(float),
                          ti[k].astype(float), Vz[k].astype(float), Vo[k].astype(float), float(D[k]), float(tz[k]),
                          pixel))
    return out


def _read(path, convert):
    import xarray as xr
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        raise InputError("data", f"file not found: {path}")
    try:
        with xr.open_dataset(path) as ds:
            return convert(ds.load())
    except (OSError, ValueError) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError("data", f"{path} is not a readable netCDF measurement: {exc}") from None


def load(path) -> Target:
    """The mean-curve target of a measurement file."""
    return _read(path, from_measurement)


def load_specimens(path) -> list:
    """One target per specimen of a measurement file (:func:`specimens`)."""
    return _read(path, specimens)
