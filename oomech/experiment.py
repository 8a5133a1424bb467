"""A lab's own experiment, end to end: ``oomech pipeline --data DIR``.

The folder holds the lab's CSV exports and ``experiment.toml``, which names them::

    specimens = "specimens.csv"          # specimen, D_um, t_zp_um [, t0_s]
    free = ["c0", "c_f", "k_ref"]        # calibrated (default c0, k_ref)
    mesh = "graded-layers"               # FOM mesh of the calibration (default: the converged one)
    start_mesh = "coarse"                # fit on this mesh first (default coarse; "none": mesh only)
    discrepancy = true                   # name a missing effect (needs >= 2 protocols)

    [[data]]
    name = "ramp_hold"                   # a label: letters, digits, - and _
    force = "force_ramp_hold.csv"
    volumes = "volumes_ramp_hold.csv"    # optional
    case = "compression"                 # or indentation
    protocol = "ramp_hold.txt"           # a protocol file, or relaxation / cyclic
    use = "calibrate"                    # or validate (predicted at the estimate)
    t0 = "auto"                          # optional: auto or the start time in s

Stages, each writing under ``OUT``: ``import/`` (one measurement file per entry),
``calibration/`` (the route :func:`oomech.calibration.route.choose` takes: the surrogate
search with FOM verification where a surrogate covers the data, else the FOM in the loop),
``sensitivity.json`` (local sensitivities and correlations at the estimate),
``validation.json`` (the FOM at the estimate on every ``validate`` entry),
``discrepancy/`` and ``report.html`` / ``report.md``.
"""
from __future__ import annotations

import dataclasses
import logging
import re
import time
from pathlib import Path

import numpy as np
import tomllib

from oomech import io
from oomech.calibration import objective, route, targets, validation
from oomech.datasets import measurements
from oomech.discrepancy import workflow as discrepancy_workflow
from oomech.errors import InputError
from oomech.fom.mesh import DEFAULT_LEVEL
from oomech.fom.mesh import LEVELS as MESH_LEVELS
from oomech.fom.parameters import SPECS
from oomech.reports import calibration as surrogate_report
from oomech.reports import discrepancy as discrepancy_report
from oomech.reports import experiment as experiment_report
from oomech.reports import fom_calibration as fom_report
from oomech.surrogate import modelfile as surrogate_file

log = logging.getLogger(__name__)

PLAN_FILE = "experiment.toml"
USES = ("calibrate", "validate")
CASES = ("compression", "indentation")
TOP_KEYS = {"specimens", "free", "mesh", "start_mesh", "discrepancy", "discrepancy_free", "discrepancy_mesh", "data",
            "surrogate", "quantities", "max_nfev"}
DATA_KEYS = {"name", "force", "volumes", "case", "protocol", "use", "t0"}


@dataclasses.dataclass(frozen=True)
class DataFile:
    name: str
    force: Path
    volumes: Path | None
    case: str
    protocol: str                 # a file path or a named protocol
    use: str
    t0: object                    # "auto" or a float (s)


@dataclasses.dataclass(frozen=True)
class Plan:
    folder: Path
    specimens: Path
    data: tuple
    free: tuple = ("c0", "k_ref")
    mesh: str = DEFAULT_LEVEL
    start_mesh: str | None = "coarse"       # fit on this mesh first (fom_fit.calibrate); None: on mesh only
    discrepancy: bool = True
    discrepancy_free: tuple = ("c0", "k_ref")
    discrepancy_mesh: str = "coarse"
    surrogate: Path | None = None
    quantities: tuple = ("force", "volume_zp")
    max_nfev: int = 30

    def of_use(self, use: str) -> list:
        return [d for d in self.data if d.use == use]


def _file(folder: Path, where: str, value) -> Path:
    if not isinstance(value, str) or not value:
        raise InputError(where, f"must name a file in the folder, got {value!r}")
    p = (folder / value).resolve()
    if not p.is_file():
        raise InputError(where, f"no such file: {p}")
    return p


def _names(where: str, value, allowed=SPECS) -> tuple:
    if not (isinstance(value, list) and value and all(isinstance(v, str) for v in value)):
        raise InputError(where, f"must be a non-empty list of parameter names, got {value!r}")
    bad = [v for v in value if v not in allowed]
    if bad:
        raise InputError(where, f"{', '.join(map(repr, bad))} not a model parameter ('oomech params' lists them)")
    return tuple(value)


def load_plan(folder) -> Plan:
    """The folder's ``experiment.toml``, checked: every refusal names the file and the key."""
    folder = Path(folder).resolve()
    path = folder / PLAN_FILE
    if not path.is_file():
        raise InputError("--data", f"{folder} holds no {PLAN_FILE} (docs/tutorial.md shows one)")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise InputError(str(path), f"not valid TOML: {exc}") from None
    unknown = sorted(set(raw) - TOP_KEYS)
    if unknown:
        raise InputError(f"{path}: {unknown[0]}", f"unknown key; allowed: {', '.join(sorted(TOP_KEYS))}")
    entries = raw.get("data")
    if not (isinstance(entries, list) and entries):
        raise InputError(f"{path}: data", "needs at least one [[data]] table (force, case, protocol, use)")
    data, seen = [], set()
    for i, e in enumerate(entries):
        where = f"{path}: data[{i}]"
        if not isinstance(e, dict):
            raise InputError(where, "must be a table")
        unknown = sorted(set(e) - DATA_KEYS)
        if unknown:
            raise InputError(f"{where}.{unknown[0]}", f"unknown key; allowed: {', '.join(sorted(DATA_KEYS))}")
        name = e.get("name", f"data{i}")
        if not (isinstance(name, str) and re.fullmatch(r"[A-Za-z0-9_-]{1,64}", name)) or name in seen:
            raise InputError(f"{where}.name", f"must be a unique label of letters, digits, - and _, got {name!r}")
        seen.add(name)
        case = e.get("case")
        if case not in CASES:
            raise InputError(f"{where}.case", f"must be one of {', '.join(CASES)}, got {case!r}")
        use = e.get("use", "calibrate")
        if use not in USES:
            raise InputError(f"{where}.use", f"must be one of {', '.join(USES)}, got {use!r}")
        prot = e.get("protocol")
        if prot not in ("relaxation", "cyclic"):
            prot = str(_file(folder, f"{where}.protocol", prot))
        t0 = e.get("t0", "auto")
        if t0 != "auto" and not (isinstance(t0, (int, float)) and not isinstance(t0, bool) and np.isfinite(t0)):
            raise InputError(f"{where}.t0", f"must be 'auto' or a time in s, got {t0!r}")
        vol = _file(folder, f"{where}.volumes", e["volumes"]) if "volumes" in e else None
        data.append(DataFile(name, _file(folder, f"{where}.force", e.get("force")), vol, case, prot, use,
                             t0 if t0 == "auto" else float(t0)))
    if not any(d.use == "calibrate" for d in data):
        raise InputError(f"{path}: data", "at least one entry needs use = \"calibrate\"")
    kw = {}
    if "free" in raw:
        kw["free"] = _names(f"{path}: free", raw["free"])
    if "discrepancy_free" in raw:
        kw["discrepancy_free"] = _names(f"{path}: discrepancy_free", raw["discrepancy_free"])
    if "start_mesh" in raw:
        if raw["start_mesh"] not in (*MESH_LEVELS, "none"):
            raise InputError(f"{path}: start_mesh", f"must be one of {', '.join(MESH_LEVELS)} or none, got "
                                                    f"{raw['start_mesh']!r}")
        kw["start_mesh"] = None if raw["start_mesh"] == "none" else raw["start_mesh"]
    for key in ("mesh", "discrepancy_mesh"):
        if key in raw:
            if raw[key] not in MESH_LEVELS:
                raise InputError(f"{path}: {key}", f"must be one of {', '.join(MESH_LEVELS)}, got {raw[key]!r}")
            kw[key] = raw[key]
    if "discrepancy" in raw:
        if not isinstance(raw["discrepancy"], bool):
            raise InputError(f"{path}: discrepancy", f"must be true or false, got {raw['discrepancy']!r}")
        kw["discrepancy"] = raw["discrepancy"]
    if "surrogate" in raw:
        kw["surrogate"] = _file(folder, f"{path}: surrogate", raw["surrogate"])
    if "quantities" in raw:
        q = raw["quantities"]
        if not (isinstance(q, list) and q and set(q) <= {"force", "volume_zp", "volume_op"}):
            raise InputError(f"{path}: quantities", f"must be a list of force, volume_zp, volume_op; got {q!r}")
        kw["quantities"] = tuple(q)
    if "max_nfev" in raw:
        n = raw["max_nfev"]
        if not (isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= 1000):
            raise InputError(f"{path}: max_nfev", f"allowed range is [1, 1000], got {n!r}")
        kw["max_nfev"] = n
    return Plan(folder, _file(folder, f"{path}: specimens", raw.get("specimens")), tuple(data), **kw)


def import_all(plan: Plan, out) -> dict:
    """Every entry's CSVs as a measurement file ``OUT/import/<name>.nc``; name -> path."""
    paths = {}
    for d in plan.data:
        meas = measurements.import_csv(d.force, plan.specimens, d.volumes, case=d.case, protocol=d.protocol, t0=d.t0)
        paths[d.name] = io.write_netcdf(meas, Path(out) / "import" / f"{d.name}.nc")
        log.info("[import] %s: %d specimens, %d samples", d.name, meas.sizes["specimen"], meas.sizes["time"])
    return paths


def local_sensitivity(fit, laplace, names) -> dict:
    """Local sensitivities at the estimate from the fit's Jacobian (d residual / d unit
    coordinate): each parameter's share of the Jacobian's column norms, and the Laplace
    correlations (|r| >= 0.95 listed as pairs)."""
    J = np.asarray(fit.jacobian, float)
    norms = np.linalg.norm(J, axis=0)
    share = norms / norms.sum() if norms.sum() > 0 else norms
    C = np.asarray(laplace.correlation, float)
    pairs = [{"a": names[i], "b": names[j], "r": float(C[i, j])} for i in range(len(names))
             for j in range(i + 1, len(names)) if abs(C[i, j]) >= 0.95]
    return {"kind": "local, at the estimate (the fit's Jacobian)", "share": dict(zip(names, map(float, share))),
            "correlation": {"names": list(names), "matrix": C.tolist()}, "correlated_pairs": pairs}


def run(folder, out, workers: int | None = None, progress=None) -> dict:
    """The whole path on a lab's folder; returns the summary written to ``OUT/experiment.json``."""
    t_start = time.perf_counter()
    plan = load_plan(folder)
    out = Path(out)
    io.check_output(out, "--out")
    timing = {}
    t = time.perf_counter()
    paths = import_all(plan, out)
    timing["import"] = time.perf_counter() - t
    cal = [targets.load(paths[d.name]) for d in plan.of_use("calibrate")]
    val = [targets.load(paths[d.name]) for d in plan.of_use("validate")]
    label = {tg.tag: d.name for tg, d in zip(cal + val, plan.of_use("calibrate") + plan.of_use("validate"))}
    route.check_fom_runnable(cal + val)
    sur = surrogate_file.load(plan.surrogate) if plan.surrogate is not None else None
    obj = objective.Objective(quantities=plan.quantities)
    t = time.perf_counter()
    # the plan's mesh is the FOM route's; the surrogate route verifies on the coarse mesh
    # its campaigns were made on
    mesh = plan.mesh if route.choose(sur, cal).name == "fom" else "coarse"
    res = route.calibrate(cal, sur, free=plan.free, objective=obj, mesh=mesh,
                          workers=workers, max_nfev=plan.max_nfev, progress=progress, start_mesh=plan.start_mesh,
                          verify="fom")
    r = res.route
    log.info("[calibrate] route: %s (%s)", r.name, r.reason)
    if r.name == "fom":
        cal_summary = fom_report.write(res.result, out / "calibration", r.reason)
        estimates = cal_summary["estimates"]
    else:
        table = surrogate_report.write(res.result, out / "calibration")
        cal_summary = {"route": "surrogate search, FOM-verified", "why": r.reason, "table": table}
        estimates = [{"name": n, "value": float(v)} for n, v in res.fit.values.items()]
    space, u, fit, lap, mesh = res.space, res.u, res.fit, res.laplace, res.mesh
    timing["calibrate"] = time.perf_counter() - t
    sens = local_sensitivity(fit, lap, list(space.free))
    io.write_json(sens, out / "sensitivity.json")
    t = time.perf_counter()
    pv = validation.predict_protocols(space, u, val, mesh=mesh) if val else {}
    val_summary = {label.get(k, k): v["fom"] for k, v in pv.items()}
    if val:
        io.write_json(val_summary, out / "validation.json")
    timing["validate"] = time.perf_counter() - t
    disc = None
    tags = {tg.tag for tg in cal + val}
    if plan.discrepancy and len(tags) >= 2 and len(tags) == len(cal + val):
        t = time.perf_counter()
        settings = discrepancy_workflow.Settings(free=plan.discrepancy_free, mesh=plan.discrepancy_mesh,
                                                 calibration=cal[0].tag,
                                                 workers=workers or discrepancy_workflow.Settings.workers)
        dres = discrepancy_workflow.run(cal + val, settings, progress=progress)
        disc = discrepancy_report.write(dres, out / "discrepancy")
        timing["discrepancy"] = time.perf_counter() - t
    elif plan.discrepancy:
        log.info("[discrepancy] skipped: needs two or more files of different (case, protocol)")
    summary = {"folder": str(plan.folder), "route": r.name, "route_reason": r.reason, "free": list(plan.free),
               "mesh": mesh, "files": {d.name: {"use": d.use, "case": d.case, "protocol": Path(d.protocol).name,
                                                 "measurement": str(paths[d.name].relative_to(out))}
                                       for d in plan.data},
               "estimates": estimates,
               "quality": {label.get(k, k): q for k, q in (cal_summary.get("quality") or {}).items()},
               "sensitivity": sens,
               "validation": val_summary,
               "discrepancy": None if disc is None else {k: disc[k] for k in ("answer", "reason", "scores", "evidence",
                                                                              "proposal", "gap")},
               "timing_s": timing, "total_seconds": time.perf_counter() - t_start}
    io.write_json(summary, out / "experiment.json")
    experiment_report.write(out, summary)
    return summary
