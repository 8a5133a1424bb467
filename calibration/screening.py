"""Fast parameter screening on the surrogate: Morris elementary effects and Sobol indices.

SALib samples the unit box of the surrogate's inputs (log-scaled where the campaign was),
the surrogate evaluates the whole design in one batch, and SALib analyses every
observable of :mod:`oomech.calibration.observables`, with bootstrap confidence intervals.
The result is an xarray Dataset (observable x parameter) with units.
"""
from __future__ import annotations

import numpy as np
import xarray as xr

from oomech.calibration.observables import (
    UNITS,
    history_observables,
    surrogate_observables,
)
from oomech.errors import InputError
from oomech.surrogate import history

METHODS = ("morris", "sobol")


def screen(model, method: str = "morris", n: int | None = None, seed: int = 0, case: str = "compression",
           conf_level: float = 0.95, protocol=None):
    """Morris or Sobol indices of every observable over the model's box. ``model``: a
    fixed-protocol surrogate (the observables of its protocols of ``case``) or a history
    surrogate, which needs ``protocol`` (a Protocol, a named protocol or a file: the
    observables under that history, :func:`history_observables`)."""
    is_history = isinstance(model, history.HistoryModel)
    if is_history and protocol is None:
        raise InputError("protocol", "a history surrogate screens under a given protocol (a name or a file)")
    if not is_history and protocol is not None:
        raise InputError("protocol", "a fixed-protocol surrogate screens its own protocols; a protocol needs a "
                                     "history surrogate")
    if method not in METHODS:
        raise InputError("method", f"must be one of {', '.join(METHODS)}, got {method!r}")
    names = list(model.box.names)
    problem = {"num_vars": len(names), "names": names, "bounds": [[-1.0, 1.0]] * len(names)}
    if method == "morris":
        from SALib.analyze import morris as analyze
        from SALib.sample import morris as sample
        n = n or 200
        U = sample.sample(problem, n, num_levels=4, seed=seed)
    else:
        from SALib.analyze import sobol as analyze
        from SALib.sample import sobol as sample
        n = n or 1024
        if n & (n - 1):
            raise InputError("n", f"Sobol screening needs a power of two, got {n}")
        U = sample.sample(problem, n, calc_second_order=False, seed=seed)
    X = model.box.from_unit(U)
    if is_history:
        obs = history_observables(model, X, case, protocol)
    else:
        obs = surrogate_observables(model, X, case)
    if not obs:
        raise InputError("case", f"the surrogate has no {case} protocols")
    keys = list(obs)
    fields = {"morris": ("mu_star", "mu_star_conf", "sigma"), "sobol": ("S1", "S1_conf", "ST", "ST_conf")}[method]
    data = {f: np.zeros((len(keys), len(names))) for f in fields}
    for i, k in enumerate(keys):
        Y = np.asarray(obs[k], float)
        if method == "morris":
            r = analyze.analyze(problem, U, Y, conf_level=conf_level, num_levels=4, seed=seed)
        else:
            r = analyze.analyze(problem, Y, calc_second_order=False, conf_level=conf_level, seed=seed)
        for f in fields:
            data[f][i] = np.asarray(r[f], float)
    long = {"mu_star": "Morris mean absolute elementary effect (per unit-box half-width)",
            "mu_star_conf": f"{int(conf_level * 100)} % confidence half-width of mu_star",
            "sigma": "Morris standard deviation of elementary effects",
            "S1": "first-order Sobol index", "S1_conf": f"{int(conf_level * 100)} % confidence half-width of S1",
            "ST": "total-order Sobol index", "ST_conf": f"{int(conf_level * 100)} % confidence half-width of ST"}
    ds = xr.Dataset({f: (("observable", "parameter"), v,
                         {"units": "1" if f.startswith("S") else "observable units", "long_name": long[f]})
                     for f, v in data.items()},
                    coords={"observable": ("observable", keys, {"units": "1", "long_name": "observable"}),
                            "parameter": ("parameter", names, {"units": "1", "long_name": "surrogate input"}),
                            "observable_units": ("observable", [UNITS[k] for k in keys], {"units": "1", "long_name": "units of each observable"})},
                    attrs={"method": method, "samples": int(U.shape[0]), "base_n": int(n), "seed": seed, "case": case,
                           "protocol": "" if protocol is None else str(getattr(protocol, "name", protocol)),
                           "conf_level": conf_level, "dataset_hash": model.meta.get("dataset_hash", "")})
    return ds


def ranking(ds, top: float = 0.05) -> dict:
    """observable -> parameters whose (normalised) importance exceeds ``top``."""
    key = "mu_star" if "mu_star" in ds else "ST"
    out = {}
    for o in ds.observable.values:
        v = ds[key].sel(observable=o).values
        v = v / v.max() if key == "mu_star" and v.max() > 0 else v
        out[str(o)] = [str(p) for p, x in sorted(zip(ds.parameter.values, v), key=lambda z: -z[1]) if x > top]
    return out


def influential(ds, top: float = 0.05) -> list:
    """Parameters important for at least one observable (geometry excluded)."""
    keep = set()
    for v in ranking(ds, top).values():
        keep |= set(v)
    return [p for p in ds.parameter.values if p in keep and p not in ("D", "t_zp")]
