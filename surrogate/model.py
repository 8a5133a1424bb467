"""The trained surrogate: parameters in, force and volume curves (with ensemble spread) out.

Prediction is numpy only: unit inputs -> ensemble of MLPs -> scaled POD coefficients of
every output block -> curves on the protocol-aligned grid. Times follow from the
queried diameter: each protocol segment's points are stretched to that specimen's
segment durations (:mod:`oomech.datasets.grid`). Inputs outside the training box are
refused, or flagged when the model is told to (``out_of_box="flag"``); never silently
extrapolated.
"""
from __future__ import annotations

import dataclasses
import functools
import logging

import numpy as np

from oomech.errors import InputError
from oomech.surrogate.curves import UNITS, InputBox

log = logging.getLogger(__name__)
OUT_OF_BOX = ("refuse", "flag")


@dataclasses.dataclass(frozen=True)
class Surrogate:
    box: InputBox
    blocks: tuple             # ((tag, quantity), ...)
    pods: tuple               # CurvePOD per block
    coef_scale: np.ndarray    # (k,) network outputs times this are the POD coefficients
    ensemble: object          # network.Ensemble
    phase: dict               # tag -> (points,) reference times, s
    breakpoints: dict         # tag -> point index of each breakpoint
    protocols: dict           # tag -> {"case", "label", "kind", "options"}
    fixed: dict               # parameters held fixed in the campaign (SI / um)
    meta: dict                # dataset hash, versions, config, held-out metrics
    out_of_box: str = "refuse"
    #: quantity -> factor on the ensemble spread (1 where absent): the RMS of error /
    #: spread on the validation split, so that the reported spread is the error's size there
    spread_scale: dict = dataclasses.field(default_factory=dict)
    #: learned time warps (:mod:`oomech.surrogate.warp`): pieces per protocol segment (0:
    #: none) and the blocks the network's extra outputs warp (quantity or tag/quantity)
    warp_knots: int = 0
    warp_quantities: tuple = ()

    def with_out_of_box(self, mode: str) -> "Surrogate":
        if mode not in OUT_OF_BOX:
            raise InputError("out_of_box", f"must be one of {', '.join(OUT_OF_BOX)}, got {mode!r}")
        return dataclasses.replace(self, out_of_box=mode)

    def with_spread_scale(self, scales: dict) -> "Surrogate":
        """A copy whose reported spread of quantity q is the ensemble's times ``scales[q]``."""
        quantities = {q for _, q in self.blocks}
        out = {}
        for q, f in dict(scales).items():
            if q not in quantities:
                raise InputError("spread_scale", f"{q!r} is not an output quantity ({', '.join(sorted(quantities))})")
            if not (isinstance(f, (int, float)) and not isinstance(f, bool) and np.isfinite(f) and f > 0.0):
                raise InputError(f"spread_scale.{q}", f"allowed range is finite numbers > 0, got {f!r}")
            out[q] = float(f)
        return dataclasses.replace(self, spread_scale=out)

    @functools.cached_property
    def slices(self) -> tuple:
        out, a = [], 0
        for p in self.pods:
            out.append(slice(a, a + p.modes))
            a += p.modes
        return tuple(out)

    @functools.cached_property
    def warp_layout(self) -> tuple:
        """((block index, slice of the network's outputs holding its warp logits), ...)."""
        from oomech.surrogate import warp
        return warp.layout(self.blocks, self.breakpoints, self.warp_quantities, self.warp_knots,
                           start=int(self.coef_scale.size))

    @functools.cached_property
    def _warped_blocks(self) -> frozenset:
        return frozenset(b for b, _ in self.warp_layout)

    @property
    def tags(self) -> list:
        return list(self.protocols)

    # -- inputs ---------------------------------------------------------------------
    def inputs(self, params) -> np.ndarray:
        """(n, d) physical inputs from a mapping name -> value(s) or an (n, d) array."""
        if isinstance(params, np.ndarray):
            X = np.atleast_2d(params).astype(float)
            if X.shape[1] != len(self.box.names):
                raise InputError("params", f"need {len(self.box.names)} columns ({', '.join(self.box.names)}), got {X.shape[1]}")
            return X
        params = dict(params or {})
        unknown = [k for k in params if k not in self.box.names]
        for k in unknown:            # a non-input is fine where it equals what the campaign held
            base = self.fixed[k] if k in self.fixed else _defaults([k]).get(k) if _known(k) else None
            if base is not None and np.allclose(np.asarray(params[k], float), base, rtol=1e-12):
                continue
            held = f"held at {base:g} in training" if base is not None else "not an input of this surrogate"
            raise InputError(k, f"{held}; inputs are {', '.join(self.box.names)}")
        missing = [k for k in self.box.names if k not in params]
        if missing:
            defaults = _defaults(missing)
            params |= defaults
        cols = [np.atleast_1d(np.asarray(params[k], float)) for k in self.box.names]
        n = max(c.size for c in cols)
        return np.stack([np.broadcast_to(c, (n,)) for c in cols], axis=1)

    def check_box(self, X) -> list[str]:
        bad = self.box.outside(X)
        if bad and self.out_of_box == "refuse":
            raise InputError(bad[0].split(" = ")[0], bad[0] + " (pass out_of_box='flag' to predict anyway, flagged)")
        for b in bad:
            log.warning("surrogate input %s: prediction flagged as extrapolated", b)
        return bad

    # -- prediction -----------------------------------------------------------------
    def coefficients(self, X, precision: str = "float32") -> np.ndarray:
        """(M, n, k) POD coefficients of every member (``precision``: see
        :data:`oomech.surrogate.network.PRECISIONS`)."""
        return self._outputs(X, precision)[0]

    def _outputs(self, X, precision):
        """(coefficients (M, n, k), all the network's outputs (M, n, k + L): the warp
        logits are the columns :attr:`warp_layout` names)."""
        U = self.box.to_unit(X)
        H = self.ensemble(U, precision)
        return H[..., :self.coef_scale.size] * self.coef_scale.astype(H.dtype, copy=False), H

    @functools.cached_property
    def _decoder(self) -> dict:
        """Per dtype: the columns of each block in one row of all the curves, every
        block's mean there, and per block (columns, scale * basis), so that one product
        per block writes its curves into a shared array."""
        cols, a = [], 0
        for p in self.pods:
            cols.append(slice(a, a + p.mean.size))
            a += p.mean.size
        mean = np.concatenate([p.mean for p in self.pods])
        out = {}
        for dt in (np.float64, np.float32):
            out[dt] = (mean.astype(dt), tuple((c, (p.scale * p.basis).astype(dt)) for c, p in zip(cols, self.pods)))
        return out

    @functools.cached_property
    def _spread_factor(self) -> dict:
        """Per dtype: (points,) squared spread scale / (M - 1) at every column of the
        shared array (a copy made by :meth:`with_spread_scale` computes its own)."""
        M = self.ensemble.members
        f = np.concatenate([np.full(p.mean.size, self.spread_scale.get(q, 1.0) ** 2 / max(M - 1, 1))
                            for (_, q), p in zip(self.blocks, self.pods)])
        return {np.float64: f, np.float32: f.astype(np.float32)}

    def predict(self, params, spread: bool = True, check: bool = True, member: int | None = None,
                precision: str = "float32") -> dict:
        """Curves per block: {(tag, q): mean (n, points)} and, with ``spread``, the ensemble
        standard deviation (times :attr:`spread_scale`) under ``(tag, q, "std")``;
        ``member`` selects one member's curves instead of the ensemble mean (the spread is
        still the ensemble's). ``precision`` (:data:`oomech.surrogate.network.PRECISIONS`):
        float32 by default; callers that difference the outputs (calibration) ask for
        ``"auto"`` or ``"float64"``. The curves of different blocks are views of one array."""
        X = self.inputs(params)
        if check:
            self.check_box(X)
        C, logits = self._outputs(X, precision)
        M, n, k = C.shape
        Cm = C.mean(axis=0)
        # curves are linear in the coefficients: the members' spread is that of their
        # deviations from the mean; the mean (or one member) and the deviations are
        # decoded together, one (rows, modes) x (modes, points) product per block, into
        # one (rows, all points) array
        dev = spread and M > 1
        A = Cm if member is None else C[member]
        if dev:
            A = np.concatenate([A, (C - Cm).reshape(M * n, k)])
        dt = C.dtype.type
        mean, parts = self._decoder[dt]
        R = np.empty((A.shape[0], mean.size), dt)
        warped = self._warped_blocks
        for b, ((cols, B), sl) in enumerate(zip(parts, self.slices)):
            if b in warped:                  # decoded per member below
                R[:, cols] = 0.0
            else:
                np.matmul(A[:, sl], B, out=R[:, cols])
        curves = R[:n]
        curves += mean
        if spread:
            if dev:
                d = R[n:]
                d *= d
                std = d.reshape(M, n, -1).sum(axis=0)
                std *= self._spread_factor[dt]
                np.sqrt(std, out=std)
            else:
                std = np.zeros_like(curves)
        out = {}
        for key, (cols, _) in zip(self.blocks, parts):
            out[key] = curves[:, cols]
            if spread:
                out[key + ("std",)] = std[:, cols]
        if self.warp_layout:
            self._warped(out, C, logits, spread, member)
        return out

    @functools.cached_property
    def _warp_groups(self) -> tuple:
        """Warped blocks grouped by grid (same breakpoints and points: the relaxations of
        both load cases), so that each group is decoded and warped in one pass: per group
        (block indices, breakpoints, points, coefficient columns, logit columns, and per
        dtype the block-diagonal decoder (columns, G P) and the blocks' means (G, P))."""
        groups = {}
        for b, lsl in self.warp_layout:
            tag = self.blocks[b][0]
            groups.setdefault((tuple(int(x) for x in self.breakpoints[tag]), self.pods[b].mean.size), []).append((b, lsl))
        out = []
        for (bp, P), members in groups.items():
            bs = tuple(b for b, _ in members)
            ccols = np.concatenate([np.arange(self.slices[b].start, self.slices[b].stop) for b in bs])
            lcols = np.concatenate([np.arange(sl.start, sl.stop) for _, sl in members])
            D = np.zeros((ccols.size, len(bs) * P))
            a = 0
            for g, b in enumerate(bs):
                pod = self.pods[b]
                D[a:a + pod.modes, g * P:(g + 1) * P] = pod.scale * pod.basis
                a += pod.modes
            mean = np.stack([self.pods[b].mean for b in bs])
            out.append((bs, bp, P, ccols, lcols, {dt: (D.astype(dt), mean.astype(dt)) for dt in (np.float64, np.float32)}))
        return tuple(out)

    @functools.cached_property
    def _warp_spread_factors(self) -> dict:
        """Per dtype, per group of :attr:`_warp_groups`: (G,) squared spread scale / (M - 1)."""
        M = self.ensemble.members
        f = [np.array([self.spread_scale.get(self.blocks[b][1], 1.0) ** 2 / max(M - 1, 1) for b in g[0]])
             for g in self._warp_groups]
        return {dt: [x.astype(dt) for x in f] for dt in (np.float64, np.float32)}

    def _warped(self, out, C, logits, spread, member, chunk: int = 1024):
        """Overwrite the warped blocks of ``out`` (in place): each member's curve is read
        at its own warped positions, so the mean and spread are over the warped curves
        (in chunks of rows, which keeps the gathers in cache)."""
        from oomech.surrogate import warp

        M, n = C.shape[:2]
        dt = C.dtype
        for (bs, bp, P, ccols, lcols, per_dtype), f2 in zip(self._warp_groups, self._warp_spread_factors[dt.type]):
            D, mean0 = per_dtype[dt.type]
            G = len(bs)
            for r0 in range(0, n, chunk):
                r = slice(r0, min(r0 + chunk, n))
                rows = r.stop - r.start
                R = (C[:, r].take(ccols, axis=-1) @ D).reshape(M, rows, G, P)
                R += mean0
                L = logits[:, r].take(lcols, axis=-1).reshape(M, rows, G, -1)
                V = warp.read_at(R, warp.positions(L, bp, self.warp_knots, P))
                mean = V.mean(axis=0)
                pick = mean if member is None else V[member]
                for g, b in enumerate(bs):
                    out[self.blocks[b]][r] = pick[:, g]
                if spread and M > 1:
                    V -= mean
                    V *= V
                    d = V.sum(axis=0)
                    d *= f2[:, None]
                    np.sqrt(d, out=d)
                    for g, b in enumerate(bs):
                        out[self.blocks[b] + ("std",)][r] = d[:, g]

    def times(self, tag: str, D: float) -> np.ndarray:
        """Times of the grid points of ``tag`` for a specimen of diameter D (um)."""
        from oomech.datasets.spec import ProtocolSpec
        p = self.protocols[tag]
        prot = ProtocolSpec(p["kind"], tuple((k, v) for k, v in p["options"])).build(D)
        phase, bp = self.phase[tag], self.breakpoints[tag]
        tk = prot.times
        if tk.size != bp.size:
            raise InputError("protocol", f"{tag}: the protocol has {tk.size} breakpoints, the surrogate {bp.size}")
        t = np.empty_like(phase)
        for k in range(bp.size - 1):
            a, b = bp[k], bp[k + 1]
            u = (phase[a:b + 1] - phase[a]) / (phase[b] - phase[a])
            t[a:b + 1] = tk[k] + u * (tk[k + 1] - tk[k])
        return t

    def tag_for(self, case: str, protocol) -> str:
        label = protocol if isinstance(protocol, str) else getattr(protocol, "name", protocol)
        tag = f"{case}_{label}"
        if tag not in self.protocols:
            avail = ", ".join(self.protocols)
            raise InputError("protocol", f"{case} / {label!r} is not in this surrogate's training data; available: {avail}")
        return tag

    def to_dataset(self, case, protocol, params=None, sample_rate: float = 10.0):
        """The FOM's Dataset schema for one parameter set (plus ``*_std`` ensemble spread)."""
        import xarray as xr

        from oomech import __version__

        tag = self.tag_for(case, protocol)
        X = self.inputs(params)
        if X.shape[0] != 1:
            raise InputError("params", "to_dataset takes one parameter set; use predict() for batches")
        flagged = self.check_box(X)
        pred = self.predict(X, spread=True, check=False, precision="float64")   # the FOM's float64 schema
        vals = dict(zip(self.box.names, X[0]))
        D = vals.get("D", self.fixed.get("D", _defaults(["D"])["D"]))
        ts = self.times(tag, D)
        from oomech.datasets.spec import ProtocolSpec
        p = self.protocols[tag]
        prot = ProtocolSpec(p["kind"], tuple((k, v) for k, v in p["options"])).build(D)
        t = np.arange(int(np.floor(prot.duration * sample_rate + 1e-9)) + 1) / sample_rate
        delta_t = prot(t)
        data = {
            "delta": ("time", delta_t, {"units": "1", "long_name": "global strain u/D"}),
            "displacement": ("time", delta_t * D, {"units": "um", "long_name": "total approach u"}),
            "delta_step": ("step_time", prot(ts), {"units": "1", "long_name": "global strain at grid points"}),
        }
        long = {"force": "reaction force", "volume_zp": "ZP volume V/V0", "volume_op": "OP volume V/V0"}
        for q in ("force", "volume_zp", "volume_op"):
            m, s = pred[(tag, q)][0], pred[(tag, q, "std")][0]
            data[q] = ("time", np.interp(t, ts, m), {"units": UNITS[q], "long_name": long[q]})
            data[f"{q}_std"] = ("time", np.interp(t, ts, s), {"units": UNITS[q], "long_name": f"ensemble spread of {q}"})
            data[f"{q}_step"] = ("step_time", m, {"units": UNITS[q], "long_name": f"{long[q]} at grid points"})
        ds = xr.Dataset(data, coords={"time": ("time", t, {"units": "s", "long_name": "time"}),
                                      "step_time": ("step_time", ts, {"units": "s", "long_name": "grid point time"})})
        ds.attrs = {"model": "surrogate", "case": case, "protocol": p["label"], "status": "ok", "reason": "",
                    "version": __version__, "params": _json({k: float(v) for k, v in vals.items()} | self.fixed),
                    "dataset_hash": self.meta.get("dataset_hash", ""), "members": int(self.ensemble.members),
                    "out_of_box": "; ".join(flagged), "D_um": float(D),
                    "protocol_times": prot.times.tolist(), "protocol_delta": prot.delta.tolist()}
        return ds


def _json(d):
    import json
    return json.dumps(d, sort_keys=True)


def _known(name) -> bool:
    from oomech.fom.parameters import SPECS
    return name in SPECS or name in ("D", "t_zp")


def _defaults(names) -> dict:
    from oomech.fom.mesh import Geometry
    from oomech.fom.parameters import Parameters
    p, g = Parameters(), Geometry()
    out = {}
    for n in names:
        if n in ("D", "t_zp"):
            out[n] = getattr(g, n)
        else:
            out[n] = float(p[n])
    return out
