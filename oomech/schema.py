"""The Dataset of one model run, built and read here for every model.

The full-order model, the POD regression and POD-Galerkin ROMs and the surrogate answer
``oomech.api.simulate`` with this one schema (the data model; :mod:`oomech.io` does the
encoding):

* coordinates ``time`` (the protocol sampled at ``sample_rate``, s) and ``step_time``
  (the model's own grid: converged solver steps, snapshot or grid points, s);
* on ``time``: ``delta`` (1), ``displacement`` (um), ``force`` (uN), ``volume_zp`` and
  ``volume_op`` (relative volumes V/V0, 1), linear in time between grid points;
* on ``step_time``: ``delta_step``, ``force_step``, ``volume_zp_step``, ``volume_op_step``;
* attributes :data:`CORE_ATTRS`: the model, the load case and protocol (name, breakpoint
  times and strains), the geometry (``D_um``, ``t_zp_um``), every Table 1 parameter as
  ``param_<name>`` in SI with ``param_<name>_units``, ``status`` / ``reason``, the
  package version and the CF attributes ``Conventions``, ``title``, ``history``.

A model adds variables and attributes of its own (solver statistics, ensemble spread,
fields); :data:`MODEL_ATTRS` lists the attributes each adds. Every variable carries
``units`` and ``long_name``.
"""
from __future__ import annotations

import datetime

import numpy as np
import xarray as xr

from oomech import __version__
from oomech.fom.mesh import Geometry
from oomech.fom.parameters import SPECS, Parameters

CONVENTIONS = "CF-1.8"
#: output -> (units, long name)
OUTPUTS = {"force": ("uN", "reaction force on the loading body"),
           "volume_zp": ("1", "relative zona volume V/V0"),
           "volume_op": ("1", "relative ooplasm volume V/V0")}
CORE_VARIABLES = ("delta", "displacement", *OUTPUTS, "delta_step", *(f"{q}_step" for q in OUTPUTS))
CORE_ATTRS = ("model", "case", "protocol", "protocol_times", "protocol_delta", "D_um", "t_zp_um", "status",
              "reason", "version", "Conventions", "title", "history")
#: the FOM's own attributes: mesh, solver statistics, time-integration settings
FOM_ATTRS = ("mesh_level", "n_elements", "n_dofs", "penalty_MPa_per_um", "n_steps", "n_step_cuts",
             "newton_iterations_per_step", "wall_time_s", "time_evaluate_s", "time_solve_s", "time_constitutive_s",
             "time_assembly_s", "n_newton_iterations", "linear_solver", "viscous_substeps", "viscous_scheme",
             "viscous_stretch", "time_scheme", "step_force_tol_uN", "step_volume_tol", "step_force_rtol", "step_max_delta", "step_slow_rate_per_s",
             "step_slow_factor", "fixed_step_times")
#: the attributes each model may add to :data:`CORE_ATTRS` and ``param_*``; the ROMs' set
#: holds the POD-Galerkin ROM's, which marches the FOM's solver and reports its statistics
MODEL_ATTRS = {
    "fom": FOM_ATTRS,
    "rom": FOM_ATTRS + ("rom_kind", "rom_modes", "rom_sampling", "rom_sampled", "dataset_hash"),
    "surrogate": ("dataset_hash", "members", "out_of_box", "mesh_level"),
    "history": ("dataset_hash", "members"),
}
_MODEL_TITLES = {"fom": "full-order finite-element model", "rom": "POD reduced model", "surrogate": "neural surrogate",
                 "history": "recurrent surrogate of loading histories"}


def variable(dims, data, units: str, long_name: str):
    """One variable's (dims, values, attributes) in the schema's form."""
    return (dims, np.asarray(data, dtype=float), {"units": units, "long_name": long_name})


def parameter_attrs(params) -> dict:
    """``param_<name>`` (SI) and ``param_<name>_units`` for every Table 1 parameter, those
    not in ``params`` at their defaults."""
    full = Parameters({k: v for k, v in dict(params or {}).items() if k in SPECS})
    out = {}
    for k in SPECS:
        v = full[k]
        out[f"param_{k}"] = int(v) if SPECS[k].integer else float(v)
        out[f"param_{k}_units"] = SPECS[k].unit
    return out


def output_times(t_end: float, sample_rate: float = 10.0) -> np.ndarray:
    """The run Dataset's ``time`` coordinate: 0, 1/rate, ... up to ``t_end``."""
    return np.arange(int(np.floor(float(t_end) * sample_rate + 1e-9)) + 1) / sample_rate


def run_dataset(model: str, case: str, protocol, geometry, params, step_time, step_outputs: dict,
                sample_rate: float = 10.0, delta_step=None, status: str = "ok", reason: str = "",
                step_variables: dict | None = None, time_variables: dict | None = None, coords: dict | None = None,
                attrs: dict | None = None, title: str | None = None) -> xr.Dataset:
    """The Dataset of one run.

    ``protocol``: a :class:`oomech.fom.protocol.Protocol` (``name``, ``times``, ``delta``,
    callable); ``geometry``: anything with ``D`` and ``t_zp`` (um); ``params``: the run's
    Table 1 values (SI; the rest at their defaults); ``step_outputs``: output -> values on
    ``step_time``; ``step_variables`` / ``time_variables``: extra name -> (dims, values,
    attributes); ``attrs``: the model's own attributes (:data:`MODEL_ATTRS`)."""
    t_step = np.asarray(step_time, dtype=float)
    missing = [q for q in OUTPUTS if q not in step_outputs]
    if missing:
        raise ValueError(f"run_dataset: step_outputs lacks {', '.join(missing)}")
    t_end = float(t_step[-1])
    time = output_times(t_end, sample_rate)
    delta = np.asarray(protocol(time), dtype=float)
    d_step = np.asarray(protocol(t_step) if delta_step is None else delta_step, dtype=float)
    D = float(geometry.D)
    data = {"delta": variable("time", delta, "1", "global strain u/D"),
            "displacement": variable("time", delta * D, "um", "total approach of the rigid bodies u = delta D")}
    for q, (units, long_name) in OUTPUTS.items():
        v = np.asarray(step_outputs[q], dtype=float)
        data[q] = variable("time", np.interp(time, t_step, v), units, long_name)
    data["delta_step"] = variable("step_time", d_step, "1", "global strain at the model's grid points")
    for q, (units, long_name) in OUTPUTS.items():
        data[f"{q}_step"] = variable("step_time", step_outputs[q], units, f"{long_name} at the model's grid points")
    data.update(step_variables or {})
    data.update(time_variables or {})
    all_coords = {"time": ("time", time, {"units": "s", "long_name": "time"}),
                  "step_time": ("step_time", t_step, {"units": "s", "long_name": "time of the model's grid points"})}
    all_coords.update(coords or {})
    a = {"model": model, "case": case, "protocol": str(protocol.name),
         "protocol_times": np.asarray(protocol.times, dtype=float), "protocol_delta": np.asarray(protocol.delta, dtype=float),
         "D_um": D, "t_zp_um": float(geometry.t_zp), "status": status, "reason": reason, "version": __version__,
         "Conventions": CONVENTIONS,
         "title": title or f"oomech {case} {protocol.name}: {_MODEL_TITLES.get(model, model)}",
         "history": f"{datetime.datetime.now().isoformat(timespec='seconds')} oomech {__version__} simulate "
                    f"(model={model})"}
    a.update(parameter_attrs(params))
    a.update(attrs or {})
    return xr.Dataset(data, coords=all_coords, attrs=a)


def params_of(ds) -> dict:
    """The Table 1 values of a run Dataset (SI), from its ``param_*`` attributes."""
    a = ds.attrs
    return {n[len("param_"):]: a[n] for n in a if n.startswith("param_") and not n.endswith("_units")}


def geometry_of(ds):
    """The specimen geometry of a run Dataset."""
    return Geometry(float(ds.attrs["D_um"]), float(ds.attrs["t_zp_um"]))
