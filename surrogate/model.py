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
import importlib.util
import logging
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from oomech import schema
from oomech.datasets import inputs
from oomech.datasets.spec import GEOMETRY, ProtocolSpec
from oomech.errors import InputError
from oomech.fom.mesh import Geometry
from oomech.fom.parameters import SPECS
from oomech.fom.solver_table import of_revision
from oomech.surrogate import warp
from oomech.surrogate.curves import InputBox
from oomech.surrogate.network import precision_dtype

log = logging.getLogger(__name__)
OUT_OF_BOX = ("refuse", "flag")
#: rows per thread below which a batch is predicted in one thread
PARALLEL_ROWS = 1024
#: most threads a batch is split between by default
MAX_WORKERS = 8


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
    #: blocks warped as a residual (quantity or tag/quantity; these take precedence over
    #: ``warp_quantities``): their leading ``smooth_modes`` POD modes stay on the fixed grid
    residual_quantities: tuple = ()
    smooth_modes: int = 0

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
        return warp.layout(self.blocks, self.breakpoints, tuple(self.warp_quantities) + tuple(self.residual_quantities),
                           self.warp_knots, start=int(self.coef_scale.size))

    @functools.cached_property
    def residual_layout(self) -> tuple:
        """((block index, slice of the network's outputs holding its smooth coefficients),
        ...) of the blocks warped as a residual, behind every warp's logits."""
        end = int(self.coef_scale.size) + sum(sl.stop - sl.start for _, sl in self.warp_layout)
        return warp.residual_layout(self.blocks, [p.modes for p in self.pods], self.residual_quantities,
                                    self.smooth_modes, self.warp_knots, start=end)

    @property
    def n_outputs(self) -> int:
        """The network's outputs: coefficients, warp logits, smooth coefficients."""
        return warp.n_outputs(self.coef_scale.size, self.warp_layout, self.residual_layout)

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
            base = self.fixed[k] if k in self.fixed else inputs.defaults([k]).get(k) if inputs.known(k) else None
            if base is not None and np.allclose(np.asarray(params[k], float), base, rtol=1e-12):
                continue
            held = f"held at {base:g} in training" if base is not None else "not an input of this surrogate"
            raise InputError(k, f"{held}; inputs are {', '.join(self.box.names)}")
        missing = [k for k in self.box.names if k not in params]
        if missing:
            defaults = inputs.defaults(missing)
            params |= defaults
        cols = [np.atleast_1d(np.asarray(params[k], float)) for k in self.box.names]
        n = max(c.size for c in cols)
        return np.stack([np.broadcast_to(c, (n,)) for c in cols], axis=1)

    def check_domain(self, X) -> None:
        """Refuse inputs outside the physics whatever ``out_of_box`` says: non-finite
        values, parameters outside their Table 1 range, non-positive geometry."""
        X = np.atleast_2d(np.asarray(X, float))
        for j, name in enumerate(self.box.names):
            col = X[:, j]
            if not np.all(np.isfinite(col)):
                raise InputError(name, f"must be finite, got {col[~np.isfinite(col)][0]!r} (refused also with "
                                       f"out_of_box='flag')")
            if name in SPECS:
                for v in (col.min(), col.max()):
                    SPECS[name].check(float(v))
            elif name in GEOMETRY and not (col.min() >= GEOMETRY[name][0] and col.max() <= GEOMETRY[name][1]):
                lo, hi = GEOMETRY[name]
                raise InputError(name, f"allowed range is [{lo:g}, {hi:g}] um, got "
                                       f"{col.min() if col.min() < lo else col.max():g}")

    def check_box(self, X) -> list[str]:
        self.check_domain(X)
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
                precision: str = "float32", workers: int | None = None) -> dict:
        """Curves per block: {(tag, q): mean (n, points)} and, with ``spread``, the ensemble
        standard deviation (times :attr:`spread_scale`) under ``(tag, q, "std")``;
        ``member`` selects one member's curves instead of the ensemble mean (the spread is
        still the ensemble's). ``precision`` (:data:`oomech.surrogate.network.PRECISIONS`):
        float32 by default; callers that difference the outputs (calibration) ask for
        ``"auto"`` or ``"float64"``. The curves of different blocks are views of one array.

        Batches of at least 2 x :data:`PARALLEL_ROWS` rows are split between ``workers``
        threads (default: the CPU count, at most :data:`MAX_WORKERS`), each predicting its
        own rows with single-threaded BLAS: every pass of the prediction then runs on all
        cores, not only the matrix products. A row's result does not depend on the split
        beyond round-off."""
        X = self.inputs(params)
        if check:
            self.check_box(X)
        if member is not None and not (isinstance(member, (int, np.integer)) and 0 <= member < self.ensemble.members):
            raise InputError("member", f"allowed range is integers 0 to {self.ensemble.members - 1}, got {member!r}")
        n = X.shape[0]
        dt = precision_dtype(precision, n)
        name = "float32" if dt is np.float32 else "float64"
        mean, parts = self._decoder[dt]
        curves = np.empty((n, mean.size), dt)
        std = np.empty((n, mean.size), dt) if spread else None
        ranges = _row_ranges(n, _workers(workers)) if n >= 2 * PARALLEL_ROWS or workers is not None else [slice(0, n)]

        def rows(r):
            self._predict_rows(X[r], curves[r], None if std is None else std[r], member, name)

        limits = _blas_limits() if len(ranges) > 1 else None
        if limits is None:
            rows(slice(0, n))
        else:
            with limits, ThreadPoolExecutor(len(ranges)) as ex:
                list(ex.map(rows, ranges))
        out = {}
        for key, (cols, _) in zip(self.blocks, parts):
            out[key] = curves[:, cols]
            if spread:
                out[key + ("std",)] = std[:, cols]
        return out

    @functools.cached_property
    def _plain_plan(self) -> dict:
        """Per dtype, for the blocks that are not warped: the number of their points, per
        block (its columns in the shared array, its columns among those points, its
        coefficients' columns, scale * basis, its mean) and per point the squared spread
        scale / (M - 1)."""
        mean, parts = self._decoder[np.float64]
        f = self._spread_factor[np.float64]
        plain, a = [], 0
        for b, ((cols, B), sl) in enumerate(zip(parts, self.slices)):
            if b not in self._warped_blocks:
                w = cols.stop - cols.start
                plain.append((cols, slice(a, a + w), sl, B, mean[cols]))
                a += w
        fc = np.concatenate([f[cols] for cols, *_ in plain]) if plain else np.zeros(0)
        return {dt: (a, tuple((cols, cc, sl, B.astype(dt), m.astype(dt)) for cols, cc, sl, B, m in plain), fc.astype(dt))
                for dt in (np.float64, np.float32)}

    def _predict_rows(self, X, curves, std, member, precision):
        """Write the mean (or one member's) curves of the rows X into ``curves`` and, when
        ``std`` is given, the scaled ensemble spread into it (both (n, all points))."""
        C, logits = self._outputs(X, precision)
        M, n, k = C.shape
        spread = std is not None
        dt = C.dtype.type
        width, plain, f = self._plain_plan[dt]
        Cm = C.mean(axis=0)
        A = Cm if member is None else C[member]
        # the blocks that are not warped (those are decoded per member in _warped): curves
        # are linear in the coefficients, so the members' spread is that of their
        # deviations from the mean; the mean (or one member) and the deviations are
        # decoded together, one (rows, modes) x (modes, points) product per block, into
        # one array of those blocks' points
        if spread and M > 1:
            A = np.concatenate([A, (C - Cm).reshape(M * n, k)])
            R = np.empty((A.shape[0], width), dt)
            for cols, cc, sl, B, mb in plain:
                np.matmul(A[:, sl], B, out=R[:, cc])
                np.add(R[:n, cc], mb, out=curves[:, cols])
            d = R[n:]
            d *= d
            s = np.sum(d.reshape(M, n, -1), axis=0, out=R[:n])
            s *= f
            np.sqrt(s, out=s)
            for cols, cc, *_ in plain:
                std[:, cols] = s[:, cc]
        else:
            for cols, cc, sl, B, mb in plain:
                o = curves[:, cols]
                np.matmul(A[:, sl], B, out=o)
                o += mb
            if spread:                       # one member: no spread, the warped blocks' included
                std[...] = 0.0
        if self.warp_layout:
            self._warped(curves, std, C, logits, member)

    @functools.cached_property
    def _warp_plan(self) -> tuple:
        """Every warped block, read side by side in one pass: (block indices, their grids
        ((breakpoints, points), ...), their logit columns, and per dtype their decoders
        (modes, P + 1) and the whole-warped ones' means (P + 1,) ((index among them, mean),
        ...), both with the end point repeated (:class:`oomech.surrogate.warp.Reader`; a
        residual warp's mean stays on the fixed grid), per output point the squared spread
        scale / (M - 1), and per residual block (its index among them, its smooth coefficients' columns, its mean
        (P,) and the decoder (smooth modes, P) of its leading modes))."""
        M = self.ensemble.members
        bs = tuple(b for b, _ in self.warp_layout)
        grids = tuple((tuple(int(x) for x in self.breakpoints[self.blocks[b][0]]), self.pods[b].mean.size) for b in bs)
        lcols = np.concatenate([np.arange(sl.start, sl.stop) for _, sl in self.warp_layout])
        Ds = [self.pods[b].scale * self.pods[b].basis for b in bs]
        Ds = [np.concatenate([D, D[:, -1:]], axis=1) for D in Ds]
        smooth = dict(self.residual_layout)
        # the mean of a residual block is added after the read, once (it is on the fixed grid
        # and the same for every member: the spread does not see it)
        whole = [(g, np.append(self.pods[b].mean, self.pods[b].mean[-1])) for g, b in enumerate(bs) if b not in smooth]
        f2 = np.concatenate([np.full(self.pods[b].mean.size, self.spread_scale.get(self.blocks[b][1], 1.0) ** 2
                                     / max(M - 1, 1)) for b in bs])
        # a smooth coefficient is scaled as the block's POD coefficients (sqrt(points))
        res = [(g, smooth[b], self.pods[b].mean,
                np.sqrt(self.pods[b].mean.size) * self.pods[b].scale * self.pods[b].basis[:smooth[b].stop - smooth[b].start])
               for g, b in enumerate(bs) if b in smooth]
        return bs, grids, lcols, {dt: (tuple(D.astype(dt) for D in Ds), tuple((g, m.astype(dt)) for g, m in whole),
                                       f2.astype(dt), tuple((g, sl, m.astype(dt), D1.astype(dt)) for g, sl, m, D1 in res))
                                  for dt in (np.float64, np.float32)}

    @functools.cached_property
    def _warp_columns(self) -> tuple:
        """For the compiled reduction (:func:`oomech.surrogate._warp_jit.member_stats`): per
        warped output point its column in the shared array, its column among the residual
        blocks' smooth parts (-1: none) and per residual block (index among the warped
        ones, first column there)."""
        bs, grids, _, _ = self._warp_plan
        _, parts = self._decoder[np.float64]
        smooth = dict(self.residual_layout)
        colmap, scol, soff, a = [], [], [], 0
        for g, (b, (_, P)) in enumerate(zip(bs, grids)):
            colmap.append(np.arange(parts[b][0].start, parts[b][0].stop))
            if b in smooth:
                scol.append(np.arange(a, a + P))
                soff.append((g, a))
                a += P
            else:
                scol.append(np.full(P, -1))
        return np.concatenate(colmap).astype(np.intp), np.concatenate(scol).astype(np.intp), tuple(soff), a

    def _warped(self, curves, std, C, logits, member, chunk_points: int = 1 << 17):
        """Write the warped blocks' curves into ``curves`` and, unless ``std`` is None,
        their spread into ``std`` (both (n, all points)): each member's curve is read at its
        own warped positions, so the mean and spread are over the warped curves. All warped
        blocks go through one :class:`~oomech.surrogate.warp.Reader`, as many rows at a time
        as keep its work arrays near ``chunk_points`` points (in cache); with the compiled
        read the members' curves are read and reduced in one compiled pass per row."""
        M, n = C.shape[:2]
        dt = C.dtype.type
        bs, grids, lcols, per_dtype = self._warp_plan
        Ds, whole, f2, residual = per_dtype[dt]
        m = sum(P for _, P in grids)
        c = max(1, min(n, int(chunk_points) // (M * m)))
        rd = warp.reader(M * c, grids, self.warp_knots, dt)
        cols = [rd.columns(g) for g in range(len(bs))]
        outs = [rd.outputs(g) for g in range(len(bs))]
        spread = std is not None and M > 1
        fused = isinstance(rd, warp.CompiledReader)
        if fused:
            colmap, scol, soff, m_res = self._warp_columns
            post = np.zeros(m, dt)
            for g, _, m_b, _ in residual:
                post[outs[g]] = m_b
            sbuf = np.empty((M, c, max(m_res, 1)), dt)
            soff = dict(soff)
        else:
            smooth_mean = {g: m_b for g, _, m_b, _ in residual}
            _, parts = self._decoder[dt]
            out = {}
            for b in bs:
                out[self.blocks[b]] = curves[:, parts[b][0]]
                if spread:
                    out[self.blocks[b] + ("std",)] = std[:, parts[b][0]]
            buf = np.empty((c, m), dt)
            sbuf = {g: np.empty((M, c, D1.shape[1]), dt) for g, _, _, D1 in residual}
        for r0 in range(0, n, c):
            r = slice(r0, min(r0 + c, n))
            k = r.stop - r.start
            R = rd.curves(M * k).reshape(M, k, -1)
            for g, b in enumerate(bs):
                np.matmul(C[:, r, self.slices[b]], Ds[g], out=R[:, :, cols[g]])
            for g, mean_g in whole:
                R[:, :, cols[g]] += mean_g
            if fused:
                for g, sl, _, D1 in residual:        # the smooth part, on the fixed grid
                    np.matmul(logits[:, r, sl], D1, out=sbuf[:, :k, soff[g]:soff[g] + D1.shape[1]])
                rd.member_stats(logits, lcols, r0, k, sbuf[:, :k], scol, post, colmap, f2,
                                -1 if member is None else int(member), spread, curves, std)
                continue
            V = rd(logits[:, r].take(lcols, axis=-1).reshape(M * k, -1)).reshape(M, k, m)
            for g, sl, _, D1 in residual:            # the smooth part, on the fixed grid
                sm = np.matmul(logits[:, r, sl], D1, out=sbuf[g][:, :k])
                V[:, :, outs[g]] += sm
            mean = np.mean(V, axis=0, out=buf[:k])
            pick = mean if member is None else V[member]
            for g, b in enumerate(bs):
                if g in smooth_mean:
                    np.add(pick[:, outs[g]], smooth_mean[g], out=out[self.blocks[b]][r])
                else:
                    out[self.blocks[b]][r] = pick[:, outs[g]]
            if spread:
                V -= mean
                V *= V
                d = np.sum(V, axis=0, out=buf[:k])
                d *= f2
                np.sqrt(d, out=d)
                for g, b in enumerate(bs):
                    out[self.blocks[b] + ("std",)][r] = d[:, outs[g]]

    def times(self, tag: str, D: float) -> np.ndarray:
        """Times of the grid points of ``tag`` for a specimen of diameter D (um)."""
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
        """The run Dataset (:mod:`oomech.schema`) for one parameter set, plus the ensemble
        spread ``<output>_std``; inputs held fixed in training (or at Table 1) fill the rest."""
        tag = self.tag_for(case, protocol)
        X = self.inputs(params)
        if X.shape[0] != 1:
            raise InputError("params", "to_dataset takes one parameter set; use predict() for batches")
        flagged = self.check_box(X)
        pred = self.predict(X, spread=True, check=False, precision="float64")   # the FOM's float64 schema
        vals = {k: float(v) for k, v in self.fixed.items()} | {k: float(v) for k, v in zip(self.box.names, X[0])}
        geo = inputs.defaults(["D", "t_zp"]) | {k: vals[k] for k in ("D", "t_zp") if k in vals}
        geometry = Geometry(geo["D"], geo["t_zp"])
        ts = self.times(tag, geometry.D)
        p = self.protocols[tag]
        prot = ProtocolSpec(p["kind"], tuple((k, v) for k, v in p["options"])).build(geometry.D)
        prot = dataclasses.replace(prot, name=p["label"])
        outputs = {q: pred[(tag, q)][0] for q in ("force", "volume_zp", "volume_op")}
        t = schema.output_times(ts[-1], sample_rate)
        spread = {f"{q}_std": schema.variable("time", np.interp(t, ts, pred[(tag, q, "std")][0]), schema.OUTPUTS[q][0],
                                              f"ensemble spread of {q}")
                  for q in outputs}
        attrs = {"dataset_hash": self.meta.get("dataset_hash", ""), "members": int(self.ensemble.members),
                 "out_of_box": "; ".join(flagged), "mesh_level": str(self.meta.get("fom", {}).get("mesh", ""))}
        return schema.run_dataset("surrogate", case, prot, geometry, vals, ts, outputs, sample_rate=sample_rate,
                                  time_variables=spread, attrs=attrs)


def fom_solver(meta) -> dict:
    """The FOM solver table that reproduces the runs a model learned (its ``meta["fom"]``):
    the campaign's [solver] with the defaults of the FOM revision that made it filled in
    where they have changed since (models trained before revisions were recorded: 1)."""
    fom = meta.get("fom", {})
    return of_revision(fom.get("solver", {}), int(fom.get("revision", 1)))


def prediction_threads(n: int, workers: int | None = None) -> int:
    """Threads that :meth:`Surrogate.predict` splits a batch of ``n`` rows between."""
    return len(_row_ranges(int(n), _workers(workers))) if _has_threadpoolctl() else 1


@functools.lru_cache(maxsize=1)
def _cpus() -> int:
    return os.cpu_count() or 1


def _workers(workers) -> int:
    if workers is None:
        return max(1, min(_cpus(), MAX_WORKERS))
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise InputError("workers", f"allowed range is integers >= 1, got {workers!r}")
    return int(workers)


@functools.lru_cache(maxsize=1)
def _has_threadpoolctl() -> bool:
    return importlib.util.find_spec("threadpoolctl") is not None


def _blas_limits():
    """A context that keeps BLAS single-threaded while it is open (threadpoolctl: the
    limit applies from here and is undone on exit), or None without threadpoolctl."""
    if not _has_threadpoolctl():        # pragma: no cover - installed with the ml extra
        return None
    from threadpoolctl import threadpool_limits
    return threadpool_limits(1, user_api="blas")


def _row_ranges(n: int, workers: int) -> list:
    """Contiguous row slices, one per thread: as many as ``workers`` allows with at least
    :data:`PARALLEL_ROWS` rows each (one slice for small batches)."""
    k = max(1, min(workers, n // PARALLEL_ROWS))
    if k == 1:
        return [slice(0, n)]
    edges = np.linspace(0, n, k + 1).round().astype(int)
    return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]
