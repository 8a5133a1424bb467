"""FOM campaigns on Dask distributed: resumable, idempotent, failure-tolerant.

Every (sample, case, protocol) is one task whose result is written atomically to
``DIR/parts/<task>.nc``; a rerun skips the parts already there, so a campaign can be
killed at any moment and resumed, and every sample ends up present exactly once. A
solver failure is a result (status and reason stored), not an error. Tasks run on an
embedded ``LocalCluster`` of worker processes unless a scheduler address is given;
tasks lost with a dying worker are retried.
"""
from __future__ import annotations

import dataclasses
import json
import logging
import time
from pathlib import Path

import numpy as np
import xarray as xr

from oomech import __version__, fom, io
from oomech.datasets import grid, lock, sampling
from oomech.datasets.spec import grows_from
from oomech.errors import InputError
from oomech.fom import mesh as mesh_mod
from oomech.fom.parameters import SPECS, Parameters
from oomech.fom.simulate import simulate

log = logging.getLogger(__name__)

#: wall-time budget of one sample's run, s (the reference campaign's longest take minutes)
DEFAULT_TASK_TIME_LIMIT = 3600.0


@dataclasses.dataclass(frozen=True)
class Task:
    sample: int
    case: str
    protocol: int             # index into spec.protocols
    values: tuple             # (name, value) of the sampled quantities

    def key(self, spec) -> str:
        return f"s{self.sample:06d}_{self.case}_{spec.protocols[self.protocol].label}"


def tasks(spec) -> list[Task]:
    dv = sampling.design(spec)
    out = []
    for i in range(spec.samples):
        vals = tuple(sorted((k, float(v[i])) for k, v in dv.items()))
        for case in spec.cases:
            for j in range(len(spec.protocols)):
                out.append(Task(i, case, j, vals))
    return out


def run_task(task: Task, spec, parts_dir: str, time_limit: float | None = DEFAULT_TASK_TIME_LIMIT) -> dict:
    """Run one FOM simulation and store its curves on the protocol-aligned grid (executed
    on a worker). ``time_limit`` (s, None: none): the run's wall-time budget; a run over it
    is stored as failed with its reason and what converged."""
    path = Path(parts_dir) / f"{task.key(spec)}.nc"
    if path.exists():
        return {"key": task.key(spec), "status": "present"}
    values = dict(spec.fixed) | dict(task.values)
    geo = mesh_mod.Geometry(values.pop("D", 142.71), values.pop("t_zp", 14.43))
    t0 = time.perf_counter()
    try:
        params = Parameters(values)
        prot = spec.protocols[task.protocol].build(geo.check().D, task.sample)
        want_fields = task.sample < spec.fields_samples
        steps = spec.step_times(spec.protocols[task.protocol], prot, task.sample)
        ds = simulate(task.case, prot, params, mesh=spec.mesh, geometry=geo, solver=dict(spec.solver),
                      fields=want_fields, step_times=steps, max_wall=time_limit)
        status, reason = ds.attrs["status"], ds.attrs["reason"]
        if want_fields:
            nodes = spec.grid_nodes(spec.protocols[task.protocol], task.sample)
            _write_fields(ds, grid.times(prot, nodes), grid.breakpoint_index(nodes), spec,
                          Path(parts_dir).parent / "parts_fields" / f"{task.key(spec)}.nc")
    except Exception as exc:       # a sample that cannot run is a result, not a crash
        ds = xr.Dataset(coords={"time": ("time", np.zeros(0), {"units": "s", "long_name": "time"})})
        status, reason = "failed", f"{type(exc).__name__}: {exc}"
    ps = spec.protocols[task.protocol]
    try:
        t_out = grid.times(ps.build(geo.D, task.sample), spec.grid_nodes(ps, task.sample))
    except Exception:          # invalid geometry: the failure above already says why
        t_out = np.zeros(0)
    n_ok, curves = 0, {}
    if "step_time" in ds.dims and ds.sizes["step_time"] and t_out.size:
        for v in ("delta", "force", "volume_zp", "volume_op"):
            curves[v], n_ok = grid.sample_steps(t_out, ds.step_time.values, ds[f"{v}_step"].values)
    part = xr.Dataset({v: ("time", c[:n_ok], dict(ds[v].attrs)) for v, c in curves.items()},
                      coords={"time": ("time", t_out[:n_ok], {"units": "s", "long_name": "time"})})
    part.attrs = {"sample": task.sample, "case": task.case, "protocol": ps.label,
                  "status": status, "reason": reason, "wall_time_s": time.perf_counter() - t0,
                  "steps": int(ds.sizes.get("step_time", 0)),
                  "newton_iterations_per_step": float(ds.attrs.get("newton_iterations_per_step", np.nan))}
    io.write_netcdf(part, path)
    return {"key": task.key(spec), "status": status}


def snapshot_points(n_points: int, breakpoints, count: int) -> np.ndarray:
    """Indices of ``count`` points of the aligned grid, evenly spread in index (so in phase)
    and always including every breakpoint."""
    idx = np.round(np.linspace(0, n_points - 1, count)).astype(int)
    return np.unique(np.concatenate([idx, np.asarray(breakpoints, int)]))


def _write_fields(ds, t_grid, breakpoints, spec, path):
    """Unknown vectors [u, mu, p] at points of the aligned grid (linear in time between steps)."""
    n = ds.sizes["step_time"]
    X = np.concatenate([np.stack([ds.u_r.values, ds.u_z.values], -1).reshape(n, -1), ds.mu.values, ds.p.values], axis=1)
    ts = t_grid[snapshot_points(t_grid.size, breakpoints, spec.fields_snapshots)]
    st = ds.step_time.values
    ts = ts[ts <= st[-1] + 1e-9]
    k = np.clip(np.searchsorted(st, ts), 1, max(n - 1, 1))
    w = np.where(st[k] > st[k - 1], (ts - st[k - 1]) / np.maximum(st[k] - st[k - 1], 1e-300), 1.0)
    Xs = (1 - w)[:, None] * X[k - 1] + w[:, None] * X[k]
    n_u = 2 * ds.sizes["node"]
    out = xr.Dataset({"x": (("snapshot", "dof"), Xs.astype(np.float32),
                            {"units": "um | MPa", "long_name": f"unknowns [u (um, node-major r,z), mu, p (MPa)]; u dofs: {n_u}"})},
                     coords={"snapshot_time": ("snapshot", ts, {"units": "s", "long_name": "snapshot time"}),
                             "snapshot_point": ("snapshot", snapshot_points(t_grid.size, breakpoints, spec.fields_snapshots)[:ts.size],
                                                {"units": "1", "long_name": "index of the snapshot on the aligned grid"})},
                     attrs={"n_u": n_u, "n_mu": int(ds.sizes["zp_vertex"]), "n_p": int(ds.sizes["op_vertex"])})
    io.write_netcdf(out, path)


def generate(spec, out_dir, scheduler: str | None = None, workers: int | None = None, progress=None,
             task_time_limit: float | None = DEFAULT_TASK_TIME_LIMIT) -> Path:
    """Run all missing tasks of the campaign and assemble ``DIR/campaign.nc``.
    ``task_time_limit`` (s, None: none): each run's wall-time budget (see :func:`run_task`)."""
    out = Path(out_dir)
    (out / "parts").mkdir(parents=True, exist_ok=True)
    with lock.held(out, spec.hash):
        return _generate(spec, out, scheduler, workers, progress, task_time_limit)


def folder_identity(spec) -> dict:
    """What ``DIR/spec.json`` records: the spec (and its hash) and the FOM revision."""
    return {"hash": spec.hash, "fom_revision": fom.REVISION, "spec": spec.as_dict()}


def _check_folder(spec, out):
    """Refuse a folder holding another campaign or another FOM revision's curves; a
    grown Sobol campaign may extend its earlier samples. Records the identity."""
    spec_file = out / "spec.json"
    if spec_file.exists():
        try:
            old = json.loads(spec_file.read_text())
            if not isinstance(old, dict):
                raise ValueError("not a table")
        except (OSError, ValueError) as exc:
            raise InputError("out", f"{spec_file} is unreadable ({exc}); remove the folder or choose another --out") \
                from None
        rev = old.get("fom_revision", 1)             # folders before revisions: the first
        if rev != fom.REVISION:
            raise InputError("out", f"{out} holds curves of FOM revision {rev!r}; this oomech computes revision "
                                    f"{fom.REVISION}: generate into a new folder")
        if old.get("hash") != spec.hash:
            if not grows_from(spec, old.get("spec", {})):
                raise InputError("out", f"{out} holds a different campaign (hash {old.get('hash')}, this spec "
                                        f"{spec.hash}; only more samples of a Sobol design, with grown_from, "
                                        f"can extend it)")
            log.info("growing campaign %s from %d to %d samples", spec.name, old["spec"]["samples"], spec.samples)
        else:
            return
    elif any((out / "parts").glob("*.nc")):
        raise InputError("out", f"{out} holds parts but no spec.json: not a campaign folder this spec can resume")
    io.write_json(folder_identity(spec), spec_file)


def _is_part(d) -> bool:
    return "status" in d.attrs and "time" in d.coords


def _is_fields_part(d) -> bool:
    return "x" in d.data_vars and "n_u" in d.attrs


def set_aside_corrupt_parts(parts_dir, complete=_is_part) -> list:
    """Rename part files that cannot be read as a finished part (truncated, corrupted,
    ``complete(dataset)`` false) to ``<name>.corrupt`` so they are recomputed; returns the
    new paths."""
    moved = []
    for p in sorted(Path(parts_dir).glob("*.nc")):
        try:
            with xr.open_dataset(p) as d:
                ok = complete(d)
        except Exception:                 # noqa: BLE001  (any reader failure: a broken file)
            ok = False
        if not ok:
            dest = p.with_name(p.name + ".corrupt")
            k = 1
            while dest.exists():
                dest, k = p.with_name(f"{p.name}.corrupt{k}"), k + 1
            p.rename(dest)
            moved.append(dest)
            log.warning("part %s is unreadable: set aside as %s and recomputed", p.name, dest.name)
    return moved


def _generate(spec, out, scheduler, workers, progress, task_time_limit):
    parts = out / "parts"
    _check_folder(spec, out)
    set_aside_corrupt_parts(parts)
    if (out / "parts_fields").is_dir():
        set_aside_corrupt_parts(out / "parts_fields", _is_fields_part)
    all_tasks = tasks(spec)
    restore_parts(spec, out)
    refields = _missing_fields(spec, out, all_tasks)
    for t in refields:      # curves restored (or kept) but field snapshots lost: run again
        (parts / f"{t.key(spec)}.nc").unlink()
    if refields:
        log.info("campaign %s: %d samples rerun for their missing field snapshots", spec.name, len(refields))
    todo = [t for t in all_tasks if not (parts / f"{t.key(spec)}.nc").exists()]
    log.info("campaign %s: %d tasks, %d to run", spec.name, len(all_tasks), len(todo))
    if todo:
        _run_dask(todo, spec, parts, scheduler, workers, progress, len(all_tasks) - len(todo), len(all_tasks),
                  task_time_limit)
    return assemble(spec, out)


def _missing_fields(spec, out, all_tasks) -> list:
    """Tasks whose curve part exists and ran, that should have kept field snapshots
    (sample < fields_samples) and have none: a fresh clone holds the compact curves only.
    A run that failed keeps no snapshots and is not retried for them."""
    out = Path(out)
    found = []
    for t in all_tasks:
        if t.sample >= spec.fields_samples or (out / "parts_fields" / f"{t.key(spec)}.nc").exists():
            continue
        p = out / "parts" / f"{t.key(spec)}.nc"
        if not p.exists():
            continue
        with xr.open_dataset(p) as d:
            status = str(d.attrs.get("status", ""))
        if status != "failed":
            found.append(t)
    return found


def restore_parts(spec, out) -> int:
    """Recreate missing part files from an assembled ``campaign.nc`` of the same spec, so a
    campaign can be resumed from the compact committed file alone. Returns the count."""
    out = Path(out)
    path = out / "campaign.nc"
    if not path.exists():
        return 0
    with xr.open_dataset(path) as ds:
        ds = ds.load()
    if int(ds.attrs.get("fom_revision", 1)) != fom.REVISION:
        log.warning("%s holds curves of FOM revision %s, not %d: not restored", path, ds.attrs.get("fom_revision"),
                    fom.REVISION)
        return 0
    if ds.attrs.get("spec_hash") != spec.hash:
        if not grows_from(spec, json.loads(ds.attrs.get("spec", "{}"))):
            return 0
    n = 0
    for case in spec.cases:
        for ps in spec.protocols:
            tag = f"{case}_{ps.label}"
            for i in range(min(spec.samples, ds.sizes["sample"])):
                p = out / "parts" / f"s{i:06d}_{tag}.nc"
                status = str(ds[f"status_{tag}"].values[i])
                if p.exists() or status == "missing":
                    continue
                L = int(ds[f"length_{tag}"].values[i])
                t = ds[f"time_{tag}"].values[i, :L].astype(float)
                part = xr.Dataset({v: ("time", ds[f"{v}_{tag}"].values[i, :L].astype(float),
                                       dict(ds[f"{v}_{tag}"].attrs)) for v in ("delta", "force", "volume_zp", "volume_op")},
                                  coords={"time": ("time", t, {"units": "s", "long_name": "time"})},
                                  attrs={"sample": i, "case": case, "protocol": ps.label, "status": status,
                                         "reason": str(ds[f"reason_{tag}"].values[i]), "restored_from": "campaign.nc"})
                io.write_netcdf(part, p)
                n += 1
    if n:
        log.info("restored %d parts from %s", n, path)
    return n


def _run_dask(todo, spec, parts, scheduler, workers, progress, done0, total, time_limit):
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler:
        client = Client(scheduler, set_as_default=False)
    else:
        cluster = LocalCluster(n_workers=workers or 1, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.WARNING)
        client = Client(cluster, set_as_default=False)
    try:
        t0 = time.perf_counter()
        futures = [client.submit(run_task, t, spec, str(parts), time_limit, key=f"oomech-{spec.hash}-{t.key(spec)}",
                                 retries=2, pure=False) for t in todo]
        done = done0
        for fut in as_completed(futures, loop=client.loop):
            res = fut.result()
            done += 1
            if progress is not None:
                el = time.perf_counter() - t0
                rate = (done - done0) / el if el > 0 else 0.0
                progress(done, total, el, (total - done) / rate if rate > 0 else float("nan"), res)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def assemble(spec, out_dir) -> Path:
    """Merge the parts into one netCDF: per (case, protocol) curves over sample x time."""
    out = Path(out_dir)
    parts = out / "parts"
    dv = sampling.design(spec)
    n = spec.samples
    data, coords = {}, {"sample": ("sample", np.arange(n), {"units": "1", "long_name": "sample index"})}
    for name, vals in dv.items():
        unit = "um" if name in ("D", "t_zp") else _unit(name)
        data[f"param_{name}"] = ("sample", vals, {"units": unit, "long_name": f"sampled {name}"})
    data["split"] = ("sample", sampling.split(n, spec.split, spec.seed, spec.grown_from), {"units": "1", "long_name": "train / validation / test"})
    missing = []
    for case in spec.cases:
        for ps in spec.protocols:
            tag = f"{case}_{ps.label}"
            dss = []
            for i in range(n):
                p = parts / f"s{i:06d}_{tag}.nc"
                if not p.exists():
                    missing.append(p.name)
                    dss.append(None)
                    continue
                with xr.open_dataset(p) as d:
                    dss.append(d.load())
            pdim = f"point_{tag}"
            if ps.per_sample:
                nt = _history_knots(spec, ps, tag, n, dv, data)
            else:
                nodes = spec.grid_nodes(ps)
                t_ref = grid.times(ps.build(spec.reference_D), nodes)
                nt = t_ref.size
                coords[f"phase_{tag}"] = (pdim, t_ref, {"units": "s", "long_name": f"time of each point for the "
                                                        f"reference D = {spec.reference_D:g} um ({tag})"})
                coords[f"breakpoint_{tag}"] = (f"breakpoint_{tag}", grid.breakpoint_index(nodes),
                                               {"units": "1", "long_name": f"point index of each protocol breakpoint ({tag})"})
            coords[pdim] = (pdim, np.arange(nt), {"units": "1", "long_name": f"output point of {tag}"})
            for var, unit, ln in (("time", "s", "time"), ("force", "uN", "reaction force"), ("volume_zp", "1", "ZP V/V0"),
                                  ("volume_op", "1", "OP V/V0"), ("delta", "1", "global strain")):
                arr = np.full((n, nt), np.nan)
                for i, d in enumerate(dss):
                    if d is not None and d.sizes.get("time", 0):
                        arr[i, : d.sizes["time"]] = d[var].values
                data[f"{var}_{tag}"] = (("sample", pdim), arr, {"units": unit, "long_name": f"{ln}, {tag} (NaN beyond length_{tag})"})
            data[f"length_{tag}"] = ("sample", np.array([0 if d is None else d.sizes.get("time", 0) for d in dss]),
                                     {"units": "1", "long_name": f"valid points of {tag} (curves are NaN beyond)"})
            status = np.array([("missing" if d is None else d.attrs["status"]) for d in dss])
            reason = np.array([("" if d is None else d.attrs["reason"]) for d in dss])
            data[f"status_{tag}"] = ("sample", status, {"units": "1", "long_name": f"solver status, {tag}"})
            data[f"reason_{tag}"] = ("sample", reason, {"units": "1", "long_name": f"failure reason, {tag}"})
    if missing:
        log.warning("%d parts missing (first: %s); assembled with status 'missing'", len(missing), missing[0])
    ds = xr.Dataset(data, coords=coords, attrs={
        "oomech_campaign": 1, "name": spec.name, "spec": json.dumps(spec.as_dict(), sort_keys=True),
        "spec_hash": spec.hash, "fom_revision": fom.REVISION, "version": __version__, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "cases": json.dumps(list(spec.cases)), "protocols": json.dumps([p.label for p in spec.protocols])})
    _assemble_fields(spec, out)
    path = out / "campaign.nc"
    enc = {v: {"dtype": "float32", "zlib": True, "complevel": 4} for v in ds.data_vars
           if ds[v].dtype.kind == "f" and ds[v].ndim == 2 and not v.startswith(("time_", "knot_"))}
    enc |= {v: {"zlib": True, "complevel": 4} for v in ds.data_vars if v.startswith(("time_", "knot_"))}
    io.write_netcdf(ds, path, encoding=enc)
    return path


def _history_knots(spec, ps, tag, n, dv, data) -> int:
    """Each sample's own history (a drawn protocol) into ``data``: its breakpoints at the
    sample's diameter (``knot_time_<tag>``, ``knot_delta_<tag>``) and their output-point
    indices (``breakpoint_<tag>``), padded with NaN / -1 to the longest; returns the
    longest output grid's point count (the curves' padded length)."""
    D = dv.get("D", np.full(n, dict(spec.fixed).get("D", mesh_mod.Geometry().D)))
    knots, bps, nt = [], [], 1
    for i in range(n):
        prot = ps.build(float(D[i]), i)
        nodes = spec.grid_nodes(ps, i)
        knots.append((prot.times, prot.delta))
        bps.append(grid.breakpoint_index(nodes))
        nt = max(nt, int(bps[-1][-1]) + 1)
    nk = max(k[0].size for k in knots)
    kdim = f"knot_{tag}"
    t_k, d_k, b_k = np.full((n, nk), np.nan), np.full((n, nk), np.nan), np.full((n, nk), -1, dtype=np.int64)
    for i, ((t, d), b) in enumerate(zip(knots, bps)):
        t_k[i, : t.size], d_k[i, : d.size], b_k[i, : b.size] = t, d, b
    data[f"knot_time_{tag}"] = (("sample", kdim), t_k, {"units": "s", "long_name": f"breakpoint times of each "
                                                          f"sample's history, {tag} (NaN beyond its last)"})
    data[f"knot_delta_{tag}"] = (("sample", kdim), d_k, {"units": "1", "long_name": f"global strain at each breakpoint "
                                                           f"of each sample's history, {tag}"})
    data[f"breakpoint_{tag}"] = (("sample", kdim), b_k, {"units": "1", "long_name": f"output point index of each "
                                                           f"breakpoint, {tag} (-1 beyond the last)"})
    return nt


def _assemble_fields(spec, out):
    """One file per (case, protocol) with snapshots over (sample, snapshot, dof), chunked by
    sample so POD can stream them."""
    src = out / "parts_fields"
    if spec.fields_samples == 0 or not src.exists():
        return
    for case in spec.cases:
        for ps in spec.protocols:
            tag = f"{case}_{ps.label}"
            files = [src / f"s{i:06d}_{tag}.nc" for i in range(spec.fields_samples)]
            have = [(i, f) for i, f in enumerate(files) if f.exists()]
            if not have:
                continue
            dss = []
            for _, f in have:
                with xr.open_dataset(f) as d:
                    dss.append(d.load())
            ns = max(d.sizes["snapshot"] for d in dss)
            nd = dss[0].sizes["dof"]
            x = np.full((len(have), ns, nd), np.nan, dtype=np.float32)
            t = np.full((len(have), ns), np.nan)
            for j, d in enumerate(dss):
                m = d.sizes["snapshot"]
                x[j, :m] = d.x.values
                t[j, :m] = d.snapshot_time.values
            longest = max(dss, key=lambda d: d.sizes["snapshot"])
            f_ds = xr.Dataset({"x": (("sample", "snapshot", "dof"), x, dict(dss[0].x.attrs)),
                               "snapshot_time": (("sample", "snapshot"), t, {"units": "s", "long_name": "snapshot time"}),
                               "snapshot_point": ("snapshot", longest.snapshot_point.values,
                                                  {"units": "1", "long_name": "index of each snapshot on the aligned grid"})},
                              coords={"sample": ("sample", np.array([i for i, _ in have]), {"units": "1", "long_name": "sample index"})},
                              attrs=dict(dss[0].attrs) | {"spec_hash": spec.hash, "oomech_fields": 1})
            io.write_netcdf(f_ds, out / f"fields_{tag}.nc",
                            encoding={"x": {"chunksizes": (1, ns, nd), "zlib": True, "complevel": 1}})


def _unit(name):
    return SPECS[name].unit
