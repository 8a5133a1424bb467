"""Non-intrusive POD regression: POD coefficients of the fields as functions of the
parameters, at every snapshot point of the aligned grid (time = phase of the test).

Each field (displacement, ZP chemical potential, OP pressure) has its own POD basis from
the training snapshots. For a training sample the feature vector is the coefficients of
all three fields at every snapshot point plus the force and the ZP / OP volumes at the
same points (the outputs are regressed with the fields, consistently); one radial-basis
interpolant (``scipy.interpolate.RBFInterpolator``, thin-plate spline with a linear
polynomial) over the unit parameter box maps parameters to the whole vector. At a
training parameter the coefficients are reproduced exactly, so fields come back to the
projection error. Between snapshot points values are linear in time.
"""
from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path

import numpy as np
import xarray as xr
from scipy.interpolate import RBFInterpolator

from oomech import schema
from oomech.datasets import store
from oomech.datasets.inputs import defaults
from oomech.datasets.spec import ProtocolSpec, label_of
from oomech.errors import InputError
from oomech.fom.mesh import Geometry
from oomech.rom.pod import PODResult, captured_energy, pod
from oomech.surrogate import curves, metrics

log = logging.getLogger(__name__)
FIELDS = ("u", "mu", "p")
OUTPUTS = ("force", "volume_zp", "volume_op")


@dataclasses.dataclass(frozen=True)
class Snapshots:
    """Training material of one (case, protocol): fields and curves at the snapshot points."""
    tag: str
    X: np.ndarray             # (n, d) physical inputs
    split: np.ndarray         # (n,)
    fields: np.ndarray        # (n, snapshots, dofs) float
    outputs: dict             # name -> (n, snapshots)
    points: np.ndarray        # (snapshots,) indices on the aligned grid
    n_u: int
    n_mu: int
    n_p: int
    box: object               # surrogate.curves.InputBox
    phase: np.ndarray         # reference times of the aligned grid
    breakpoints: np.ndarray
    protocol: dict            # case, label, kind, options
    spec_hash: str

    def where(self, split) -> "Snapshots":
        m = self.split == split
        return dataclasses.replace(self, X=self.X[m], split=self.split[m], fields=self.fields[m],
                                   outputs={k: v[m] for k, v in self.outputs.items()})

    def field(self, name) -> np.ndarray:
        a = {"u": 0, "mu": self.n_u, "p": self.n_u + self.n_mu}[name]
        b = {"u": self.n_u, "mu": self.n_u + self.n_mu, "p": self.n_u + self.n_mu + self.n_p}[name]
        return self.fields[..., a:b]


def load_snapshots(campaign_dir, case="compression", protocol="relaxation") -> Snapshots:
    d = Path(campaign_dir)
    ds = store.open_campaign(d / "campaign.nc")
    tag = f"{case}_{protocol}"
    fpath = d / f"fields_{tag}.nc"
    if not fpath.is_file():
        raise InputError("dataset", f"{fpath} not found: the campaign kept no field snapshots (fields_samples = 0?)")
    cs = curves.from_campaign(ds)
    with xr.open_dataset(fpath) as f:
        if f.attrs.get("oomech_fields") != 1 or f.attrs.get("spec_hash") != ds.attrs["spec_hash"]:
            raise InputError("dataset", f"{fpath} does not belong to {d / 'campaign.nc'}")
        fs = f.sample.values
        x = f.x.values.astype(float)
        pts = f.snapshot_point.values.astype(int)
        n_u, n_mu, n_p = int(f.attrs["n_u"]), int(f.attrs["n_mu"]), int(f.attrs["n_p"])
    keep = [i for i, s in enumerate(fs) if s in set(cs.sample) and np.all(np.isfinite(x[i]))]
    rows = [int(np.nonzero(cs.sample == fs[i])[0][0]) for i in keep]
    spec = cs.spec
    label = protocol
    ps = next(p for p in spec["protocols"] if label_of(p) == label)
    return Snapshots(tag, cs.X[rows], cs.split[rows], x[keep],
                     {q: cs.blocks[(tag, q)][rows][:, pts] for q in OUTPUTS}, pts, n_u, n_mu, n_p, cs.box,
                     cs.phase[tag], cs.breakpoints[tag],
                     {"case": case, "label": label, "kind": ps["kind"], "options": [list(o) for o in ps["options"]],
                 "mesh": spec.get("mesh", "coarse"), "solver": dict(spec.get("solver") or {})},
                     cs.spec_hash)


@dataclasses.dataclass(frozen=True)
class PODRegression:
    tag: str
    box: object
    bases: dict               # field -> PODResult
    U: np.ndarray             # (n, d) training inputs, unit coordinates
    Y: np.ndarray             # (n, m) training features
    layout: dict              # name -> (start, stop) in the feature vector, reshaped (snapshots, -1)
    points: np.ndarray
    n_u: int
    n_mu: int
    n_p: int
    phase: np.ndarray
    breakpoints: np.ndarray
    protocol: dict
    meta: dict
    kernel: str = "thin_plate_spline"

    @property
    def interpolant(self):
        cached = self.__dict__.get("_rbf")
        if cached is None:
            cached = RBFInterpolator(self.U, self.Y, kernel=self.kernel, degree=1)
            object.__setattr__(self, "_rbf", cached)
        return cached

    def features(self, X) -> np.ndarray:
        return self.interpolant(self.box.to_unit(X))

    def predict(self, X, fields: bool = True) -> dict:
        """Outputs (n, snapshots) and, with ``fields``, the unknown vectors (n, snapshots, dofs)."""
        X = np.atleast_2d(X)
        bad = self.box.outside(X)
        if bad:
            raise InputError(bad[0].split(" = ")[0], bad[0])
        Fv = self.features(X)
        ns = self.points.size
        out = {}
        for q in OUTPUTS:
            a, b = self.layout[q]
            out[q] = Fv[:, a:b]
        if fields:
            parts = []
            for f in FIELDS:
                a, b = self.layout[f]
                A = Fv[:, a:b].reshape(X.shape[0], ns, -1)
                parts.append(A @ self.bases[f].modes)
            out["x"] = np.concatenate(parts, axis=-1)
        return out

    def times(self, D: float) -> np.ndarray:
        p = self.protocol
        prot = ProtocolSpec(p["kind"], tuple((k, v) for k, v in p["options"])).build(D)
        t = np.empty_like(self.phase)
        for k in range(self.breakpoints.size - 1):
            a, b = self.breakpoints[k], self.breakpoints[k + 1]
            u = (self.phase[a:b + 1] - self.phase[a]) / (self.phase[b] - self.phase[a])
            t[a:b + 1] = prot.times[k] + u * (prot.times[k + 1] - prot.times[k])
        return t[self.points]


def build(snap: Snapshots, energy: float = 1.0 - 1e-8, max_modes: int | None = None) -> PODRegression:
    """POD bases and the interpolant from the training split of ``snap`` (not modified)."""
    tr = snap.where("train")
    if tr.X.shape[0] < tr.X.shape[1] + 2:
        raise InputError("dataset", f"needs at least {tr.X.shape[1] + 2} training samples with fields, has {tr.X.shape[0]}")
    bases, feats, layout, a = {}, [], {}, 0
    ns = snap.points.size
    for f in FIELDS:
        S = tr.field(f).reshape(-1, tr.field(f).shape[-1])
        bases[f] = pod(S, energy, max_modes)
        A = (tr.field(f) @ bases[f].modes.T).reshape(tr.X.shape[0], -1)
        layout[f] = (a, a + A.shape[1])
        a += A.shape[1]
        feats.append(A)
    for q in OUTPUTS:
        layout[q] = (a, a + ns)
        a += ns
        feats.append(tr.outputs[q])
    meta = {"dataset_hash": snap.spec_hash, "n_train": int(tr.X.shape[0]), "modes": {f: bases[f].k for f in FIELDS},
            "energy": energy, "snapshots": int(ns)}
    return PODRegression(snap.tag, snap.box, bases, snap.box.to_unit(tr.X), np.concatenate(feats, axis=1), layout,
                         snap.points, snap.n_u, snap.n_mu, snap.n_p, snap.phase, snap.breakpoints, snap.protocol, meta)


def field_errors(model, snap: Snapshots) -> dict:
    """Relative L2 errors of the displacement at the snapshot points: regression vs projection."""
    pred = model.predict(snap.X)["x"][..., : snap.n_u]
    ref = snap.field("u")
    proj = (ref @ model.bases["u"].modes.T) @ model.bases["u"].modes
    nrm = np.linalg.norm(ref.reshape(ref.shape[0], -1), axis=1)
    return {"u_regression": float(np.max(np.linalg.norm((pred - ref).reshape(ref.shape[0], -1), axis=1) / nrm)),
            "u_projection": float(np.max(np.linalg.norm((proj - ref).reshape(ref.shape[0], -1), axis=1) / nrm))}


def output_errors(model, snap: Snapshots) -> dict:
    pred = model.predict(snap.X, fields=False)
    return metrics.summary({(snap.tag, q): pred[q] for q in OUTPUTS}, {(snap.tag, q): snap.outputs[q] for q in OUTPUTS})


def with_modes(model, k: int) -> PODRegression:
    """A copy keeping only the first k modes of every field (the interpolant is refitted)."""
    feats, layout, a = [], {}, 0
    ns = model.points.size
    bases = {}
    for f in FIELDS:
        s, e = model.layout[f]
        kk = min(k, model.bases[f].k)
        A = model.Y[:, s:e].reshape(model.Y.shape[0], ns, -1)[:, :, :kk].reshape(model.Y.shape[0], -1)
        bases[f] = PODResult(model.bases[f].modes[:kk], model.bases[f].singular_values,
                             captured_energy(model.bases[f].singular_values, kk))
        layout[f] = (a, a + A.shape[1])
        a += A.shape[1]
        feats.append(A)
    for q in OUTPUTS:
        s, e = model.layout[q]
        layout[q] = (a, a + ns)
        a += ns
        feats.append(model.Y[:, s:e])
    return dataclasses.replace(model, bases=bases, Y=np.concatenate(feats, axis=1), layout=layout,
                               meta=model.meta | {"modes": {f: bases[f].k for f in FIELDS}})


def header(model) -> str:
    return json.dumps({"tag": model.tag, "names": list(model.box.names), "layout": model.layout,
                       "protocol": model.protocol, "meta": model.meta, "kernel": model.kernel,
                       "n": [model.n_u, model.n_mu, model.n_p]}, sort_keys=True)


def to_dataset(model, case, protocol, params=None, fields: bool = False, sample_rate: float = 10.0):
    """The run Dataset (:mod:`oomech.schema`) for one parameter set (fields at the snapshot
    points with ``fields``); inputs outside the ROM's box at Table 1."""
    label = protocol if isinstance(protocol, str) else getattr(protocol, "name", protocol)
    if f"{case}_{label}" != model.tag:
        raise InputError("protocol", f"this ROM was built for {model.tag}, not {case}_{label}")
    params = dict(params or {})
    vals = {n: float(params[n]) if n in params else defaults([n])[n] for n in model.box.names}
    X = np.array([[vals[n] for n in model.box.names]])
    pred = model.predict(X, fields=fields)
    geo = defaults(["D", "t_zp"]) | {k: vals[k] for k in ("D", "t_zp") if k in vals}
    geometry = Geometry(geo["D"], geo["t_zp"])
    p = model.protocol
    prot = dataclasses.replace(ProtocolSpec(p["kind"], tuple((k, v) for k, v in p["options"])).build(geometry.D),
                               name=label)
    ts = model.times(geometry.D)
    step_vars = {}
    if fields:
        x = pred["x"][0]
        u = x[:, : model.n_u].reshape(x.shape[0], -1, 2)
        step_vars["u_r"] = schema.variable(("step_time", "node"), u[..., 0], "um", "radial displacement")
        step_vars["u_z"] = schema.variable(("step_time", "node"), u[..., 1], "um", "axial displacement")
        step_vars["mu"] = schema.variable(("step_time", "zp_vertex"), x[:, model.n_u:model.n_u + model.n_mu], "MPa",
                                          "fluid chemical potential in the zona")
        step_vars["p"] = schema.variable(("step_time", "op_vertex"), x[:, model.n_u + model.n_mu:], "MPa",
                                         "ooplasm pressure")
    return schema.run_dataset("rom", case, prot, geometry, vals, ts, {q: pred[q][0] for q in OUTPUTS},
                              sample_rate=sample_rate, step_variables=step_vars,
                              attrs={"rom_kind": "POD regression (RBF)", "dataset_hash": model.meta.get("dataset_hash", "")})
