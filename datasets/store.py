"""Reading campaign files with schema validation (no code is ever executed from a file)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import xarray as xr

from oomech.errors import InputError
from oomech.fom.solver_table import of_revision
from oomech.io import probe_netcdf


def open_campaign(path):
    """Load and validate a campaign netCDF; errors say exactly what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise InputError("campaign", f"file not found: {path}")
    probe_netcdf(path, "campaign")
    try:
        ds = xr.open_dataset(path).load()
    except Exception as exc:          # truncated / corrupted / not netCDF
        raise InputError("campaign", f"{path} is not a readable netCDF file (truncated or corrupted?): "
                                     f"{type(exc).__name__}: {exc}") from None
    problems = validate(ds)
    if problems:
        ds.close()
        raise InputError("campaign", f"{path} is not an oomech campaign: " + "; ".join(problems))
    return ds


def validate(ds) -> list[str]:
    out = []
    if ds.attrs.get("oomech_campaign") != 1:
        return ["attribute oomech_campaign = 1 missing (a foreign file?)"]
    for a in ("spec", "spec_hash", "version", "cases", "protocols"):
        if a not in ds.attrs:
            out.append(f"attribute {a!r} missing")
    if out:
        return out
    try:
        cases, prots = json.loads(ds.attrs["cases"]), json.loads(ds.attrs["protocols"])
        json.loads(ds.attrs["spec"])
    except json.JSONDecodeError as exc:
        return [f"attribute spec/cases/protocols is not valid JSON: {exc}"]
    if "sample" not in ds.dims:
        out.append("dimension 'sample' missing")
    for name, v in ds.variables.items():
        if "units" not in v.attrs:
            out.append(f"variable {name!r} has no units")
    for c in cases:
        for p in prots:
            tag = f"{c}_{p}"
            for var in ("time", "force", "volume_zp", "volume_op", "delta"):
                name = f"{var}_{tag}"
                if name not in ds:
                    out.append(f"variable {name!r} missing")
                elif ds[name].dims != ("sample", f"point_{tag}"):
                    out.append(f"variable {name!r} has dims {ds[name].dims}, expected ('sample', 'point_{tag}')")
            if f"status_{tag}" not in ds:
                out.append(f"variable 'status_{tag}' missing")
    if "split" in ds and not set(np.unique(ds.split.values)) <= {"train", "validation", "test"}:
        out.append("variable 'split' has labels other than train/validation/test")
    return out


def solver_table(ds) -> dict:
    """The solver table ([solver] of the spec) a campaign was generated with: the FOM
    settings that models trained on it reproduce ({}: the defaults)."""
    return {str(k): v for k, v in json.loads(ds.attrs["spec"]).get("solver", [])}


def fom_solver(ds) -> dict:
    """The solver table that reproduces a campaign's runs with this FOM: its [solver], with
    the defaults of the FOM revision that made it filled in where they have changed since
    (``solver_table.of_revision``)."""
    return of_revision(solver_table(ds), int(ds.attrs.get("fom_revision", 1)))


def info(ds) -> str:
    cases, prots = json.loads(ds.attrs["cases"]), json.loads(ds.attrs["protocols"])
    lines = [f"campaign {ds.attrs.get('name')} (hash {ds.attrs['spec_hash']}, oomech {ds.attrs['version']}, "
             f"created {ds.attrs.get('created', '?')}): {ds.sizes['sample']} samples"]
    varied = [v[6:] for v in ds.data_vars if v.startswith("param_")]
    for v in varied:
        x = ds[f"param_{v}"].values
        lines.append(f"  {v}: [{x.min():.4g}, {x.max():.4g}] {ds[f'param_{v}'].attrs['units']}")
    if "split" in ds:
        s = ds.split.values
        lines.append("  split: " + ", ".join(f"{k} {int(np.sum(s == k))}" for k in ("train", "validation", "test")))
    for c in cases:
        for p in prots:
            tag = f"{c}_{p}"
            st = ds[f"status_{tag}"].values
            F = ds[f"force_{tag}"].values[st == "ok"]          # converged runs only
            peak = f"{np.nanmax(F):.4g} uN" if np.isfinite(F).any() else "none (no converged run)"
            lines.append(f"  {tag}: {int(np.sum(st == 'ok'))} ok, {int(np.sum(st == 'failed'))} failed, "
                         f"{int(np.sum(st == 'missing'))} missing; {ds.sizes[f'point_{tag}']} points; "
                         f"peak force of the converged runs {peak}")
    lines.append(f"  FOM solver table: {solver_table(ds) or 'defaults'}")
    steps = dict(json.loads(ds.attrs["spec"]).get("steps", []))
    lines.append(f"  FOM steps: {f'on a fixed grid {steps}' if steps else 'adaptive control'}")
    return "\n".join(lines)
