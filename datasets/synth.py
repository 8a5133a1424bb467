"""Synthetic experiments: "virtual oocytes" measured the way the paper measured real ones.

For each specimen: geometry drawn from D ~ N(142.71, 5.74) um and t_ZP ~ N(14.43, 0.79) um,
parameters scattered log-normally around a chosen truth, the FOM run with field snapshots,
the force sampled at 10 Hz with Gaussian sensor noise, and the ZP and OP volumes taken only
at the image times by the torus cubature (Eq. 1) on a pixelised median-plane image of the
deformed FE outline. The output has the schema of a measurement (no parameters, no truth):
``specimen`` x ``time`` force, ``specimen`` x ``image`` volumes, and the mean curves the
paper fitted. What generated it (truth, scatter, extra effects) is returned separately.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import xarray as xr
from skfem import Basis, ElementTriP2

from oomech.datasets import imaging
from oomech.fom import mesh as mesh_mod
from oomech.fom import protocol as protocol_mod
from oomech.fom import spaces as spaces_mod
from oomech.fom.parameters import Parameters
from oomech.fom.simulate import simulate


@dataclasses.dataclass(frozen=True)
class SynthSpec:
    n_specimens: int = 7
    case: str = "compression"
    protocol: str = "relaxation"
    D_mean: float = 142.71
    D_sd: float = 5.74
    t_zp_mean: float = 14.43
    t_zp_sd: float = 0.79
    scatter: tuple = (("c0", 0.10), ("nu", 0.15), ("k_ref", 0.2))    # log-normal sd
    force_noise_uN: float = 0.2
    pixel_um: float = 0.5
    mesh: str = "coarse"
    seed: int = 0
    #: the FOM's solver table (``simulate(..., solver=...)``, pairs; empty: its defaults),
    #: e.g. the accurate integration ``(("viscous_substeps", 8), ("force_tol", 0.5),
    #: ("volume_tol", 5e-4))``; like the truth it goes to the record, not the measurement
    solver: tuple = ()


def image_times(protocol, D) -> np.ndarray:
    """Relaxation: delta = 0, 0.2, 0.4, 0.6 on the ramp and 150 s, 300 s into the hold;
    otherwise every 0.1 of delta on each moving segment."""
    t, d = protocol.times, protocol.delta
    if protocol.name == "relaxation":
        t_ramp = t[1]
        ts = [np.interp(x, [0, d[1]], [0, t_ramp]) for x in (0.0, 0.2, 0.4, 0.6) if x <= d[1] + 1e-12]
        return np.array(ts + [t_ramp + 150.0, t_ramp + 300.0])
    out = [0.0]
    for a, b, da, db in zip(t[:-1], t[1:], d[:-1], d[1:]):
        if da != db:
            k = int(round(abs(db - da) / 0.1))
            out += list(np.linspace(a, b, k + 1)[1:])
    return np.array(out)


def outlines(spaces, x):
    """Deformed outer and ZP-OP interface outlines (2, n) in the half plane r >= 0."""
    cm = spaces.mesh
    m = cm.skfem()
    full = Basis(m, ElementTriP2(), intorder=1)
    u = x[: spaces.n_u].reshape(-1, 2)
    res = []
    for name in ("outer", "interface"):
        f = m.boundaries[name]
        nodes = np.unique(np.concatenate([m.facets[:, f].ravel(), full.facet_dofs[0, f]]))
        X = full.doflocs[:, nodes]
        order = np.argsort(-np.arctan2(X[1], X[0]))           # from the top pole downwards
        pts = X[:, order] + u[nodes[order]].T
        if cm.case == "compression":                          # mirror the symmetry plane
            pts = np.concatenate([pts, (pts * np.array([[1.0], [-1.0]]))[:, ::-1][:, 1:]], axis=1)
        res.append(pts)
    return res


def measure_volumes(spaces, x, pixel):
    outer, inner = outlines(spaces, x)
    v_zp = imaging.region_volume(outer, pixel, hole=inner)
    v_op = imaging.region_volume(inner, pixel)
    return v_zp, v_op


def imaged_volumes(ds, spaces, times, pixel) -> np.ndarray:
    """(len(times), 2) relative ZP and OP volumes V/V0 measured like the experiment: the
    torus cubature (Eq. 1) on pixelised images of the deformed outline, the fields of a
    FOM Dataset with ``fields=True`` interpolated linearly between its steps."""
    n = ds.sizes["step_time"]
    X = np.concatenate([np.stack([ds.u_r.values, ds.u_z.values], -1).reshape(n, -1), ds.mu.values, ds.p.values],
                       axis=1)
    v0 = measure_volumes(spaces, np.zeros(spaces.n_dofs), pixel)
    st = ds.step_time.values
    out = []
    for t in np.asarray(times, float):
        if t > st[-1] + 1e-9:
            out.append((np.nan, np.nan))
            continue
        k = int(np.clip(np.searchsorted(st, t), 1, n - 1))
        t0, t1 = st[k - 1], st[k]
        w = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
        vz, vo = measure_volumes(spaces, (1 - w) * X[k - 1] + w * X[k], pixel)
        out.append((vz / v0[0], vo / v0[1]))
    return np.array(out).reshape(-1, 2)


def generate(spec: SynthSpec, truth=None, extra_effect=None, progress=None):
    """Returns (measurement Dataset, generator record dict). ``extra_effect(params)`` may
    return modified parameters (hook for hidden effects; never written to the output)."""
    rng = np.random.default_rng(spec.seed)
    truth = truth or Parameters()
    forces, vols, record, t_img_all = [], [], [], []
    for i in range(spec.n_specimens):
        D = float(rng.normal(spec.D_mean, spec.D_sd))
        t_zp = float(rng.normal(spec.t_zp_mean, spec.t_zp_sd))
        changes = {k: truth[k] * float(np.exp(rng.normal(0.0, sd))) for k, sd in spec.scatter}
        params = truth.replace(**changes)
        if extra_effect is not None:
            params = extra_effect(params)
        geo = mesh_mod.Geometry(D, t_zp)
        prot = protocol_mod.named(spec.protocol, D)
        cm = mesh_mod.build(spec.case, geo, spec.mesh)
        ds = simulate(spec.case, prot, params, mesh=cm, fields=True, solver=dict(spec.solver))
        S = spaces_mod.build_spaces(cm)
        t_img = image_times(prot, D)
        t_img = t_img[t_img <= float(ds.step_time[-1]) + 1e-9]
        vv = imaged_volumes(ds, S, t_img, spec.pixel_um)
        F = ds.force.values + rng.normal(0.0, spec.force_noise_uN, ds.sizes["time"])
        forces.append((ds.time.values, F))
        vols.append(np.array(vv))
        t_img_all.append(t_img)
        record.append({"D": D, "t_zp": t_zp, **changes, "status": ds.attrs["status"]})
        if progress:
            progress(i + 1, spec.n_specimens)
    nt = min(len(t) for t, _ in forces)
    ni = min(len(t) for t in t_img_all)
    time = forces[0][0][:nt]
    Fm = np.stack([F[:nt] for _, F in forces])
    Vm = np.stack([v[:ni] for v in vols])
    meas = xr.Dataset(
        {"force": (("specimen", "time"), Fm, {"units": "uN", "long_name": "measured force"}),
         "volume_zp": (("specimen", "image"), Vm[..., 0], {"units": "1", "long_name": "ZP V/V0 from images (Eq. 1)"}),
         "volume_op": (("specimen", "image"), Vm[..., 1], {"units": "1", "long_name": "OP V/V0 from images (Eq. 1)"}),
         "image_time": (("specimen", "image"), np.stack([t[:ni] for t in t_img_all]), {"units": "s", "long_name": "image times"}),
         "force_mean": ("time", Fm.mean(0), {"units": "uN", "long_name": "mean force over specimens"}),
         "volume_zp_mean": ("image", Vm[..., 0].mean(0), {"units": "1", "long_name": "mean ZP V/V0"}),
         "D": ("specimen", np.array([r["D"] for r in record]), {"units": "um", "long_name": "outer diameter"}),
         "t_zp": ("specimen", np.array([r["t_zp"] for r in record]), {"units": "um", "long_name": "zona thickness"})},
        coords={"time": ("time", time, {"units": "s", "long_name": "time"}),
                "specimen": ("specimen", np.arange(spec.n_specimens), {"units": "1", "long_name": "specimen"})},
        attrs={"kind": "measurement", "case": spec.case, "protocol": spec.protocol,
               "pixel_um": spec.pixel_um, "sampling_hz": 10.0})
    return meas, {"truth": dict(truth), "specimens": record, "spec": dataclasses.asdict(spec)}
