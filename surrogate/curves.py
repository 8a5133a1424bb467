"""A campaign as learning arrays: inputs over the parameter box, curves per output block.

Inputs are the varied quantities of the campaign spec, each mapped to [-1, 1] over its
range on the spec's scale (log where the spec says log). Outputs are *blocks*: one per
(case, protocol, quantity), each a matrix samples x points on the protocol-aligned grid
(:mod:`oomech.datasets.grid`), so point j is the same phase of the test for every
sample. Only samples whose every block finished (status ok, full length) are used.
"""
from __future__ import annotations

import dataclasses
import json

import numpy as np

from oomech import tolerances
from oomech.errors import InputError

QUANTITIES = ("force", "volume_zp", "volume_op")
UNITS = {"force": "uN", "volume_zp": "1", "volume_op": "1"}


@dataclasses.dataclass(frozen=True)
class InputBox:
    """The parameter box of the training data and the map to unit coordinates."""
    names: tuple
    low: np.ndarray
    high: np.ndarray
    log: np.ndarray           # bool per input

    def to_unit(self, X) -> np.ndarray:
        """(n, d) physical values -> (n, d) in [-1, 1] inside the box."""
        X = np.atleast_2d(np.asarray(X, float))
        lo, hi, x = self.low.copy(), self.high.copy(), X.copy()
        lg = self.log
        lo[lg], hi[lg] = np.log(lo[lg]), np.log(hi[lg])
        with np.errstate(invalid="ignore", divide="ignore"):
            x[:, lg] = np.log(x[:, lg])
        return 2.0 * (x - lo) / (hi - lo) - 1.0

    def from_unit(self, U) -> np.ndarray:
        U = np.atleast_2d(np.asarray(U, float))
        lo, hi = self.low.copy(), self.high.copy()
        lg = self.log
        lo[lg], hi[lg] = np.log(lo[lg]), np.log(hi[lg])
        x = lo + (U + 1.0) * 0.5 * (hi - lo)
        x[:, lg] = np.exp(x[:, lg])
        return x

    def geometry_refusal(self, geometry: dict, held: dict, rtol: float) -> str:
        """'' where every specimen geometry of ``geometry`` (name -> um) is inside the box,
        or, for one the box does not hold, within ``rtol`` of the value ``held`` (name ->
        um) the data were made at; else the first that is not."""
        names = list(self.names)
        for g, value in geometry.items():
            if g in names:
                j = names.index(g)
                lo, hi = float(self.low[j]), float(self.high[j])
                if not lo <= value <= hi:
                    return f"{g} = {value:g} um is outside its box [{lo:g}, {hi:g}] um"
            elif abs(value - held[g]) > rtol * held[g]:
                return f"{g} = {value:g} um, it was trained at {g} = {held[g]:g} um only"
        return ""

    def outside(self, X, rtol: float = 1e-9) -> list[str]:
        """Descriptions of every value outside the box (empty when all are inside)."""
        X = np.atleast_2d(np.asarray(X, float))
        span = self.high - self.low
        ok = (X >= self.low - rtol * span) & (X <= self.high + rtol * span)    # NaN is outside
        if ok.all():
            return []
        out = []
        for j in np.flatnonzero(~ok.all(axis=0)):
            v = X[~ok[:, j], j][0]
            out.append(f"{self.names[j]} = {v:g} outside the training box [{self.low[j]:g}, {self.high[j]:g}]")
        return out


@dataclasses.dataclass(frozen=True)
class CurveSet:
    box: InputBox
    X: np.ndarray                 # (n, d) physical inputs of the usable samples
    sample: np.ndarray            # (n,) campaign sample indices
    split: np.ndarray             # (n,) train / validation / test
    blocks: dict                  # (tag, quantity) -> (n, points) curves
    phase: dict                   # tag -> (points,) reference times, s
    breakpoints: dict             # tag -> (k,) point index of each protocol breakpoint
    protocols: dict               # tag -> (case, protocol label)
    spec: dict                    # the campaign spec (as stored)
    spec_hash: str
    dropped: int                  # samples left out (a block failed or is missing)
    #: campaigns whose samples were added by :func:`combine`: ((name, spec hash, samples), ...)
    added: tuple = ()
    #: the FOM revision that made the curves (oomech.fom.REVISION; folders before revisions: 1)
    fom_revision: int = 1

    def subset(self, mask) -> "CurveSet":
        mask = np.asarray(mask)
        return dataclasses.replace(self, X=self.X[mask], sample=self.sample[mask], split=self.split[mask],
                                   blocks={k: v[mask] for k, v in self.blocks.items()})

    def where(self, split: str) -> "CurveSet":
        return self.subset(self.split == split)

    @property
    def n(self) -> int:
        return self.X.shape[0]


def box_of(spec: dict) -> InputBox:
    """The input box of a campaign's spec dictionary (its [vary] ranges and scales)."""
    vary = spec["vary"]
    return InputBox(tuple(v["name"] for v in vary), np.array([v["low"] for v in vary], float),
                    np.array([v["high"] for v in vary], float), np.array([v["scale"] == "log" for v in vary], bool))


def from_campaign(ds) -> CurveSet:
    """Learning arrays from a validated campaign Dataset (see :func:`oomech.datasets.store.open_campaign`)."""
    spec = json.loads(ds.attrs["spec"])
    box = box_of(spec)
    names = box.names
    X = np.stack([ds[f"param_{n}"].values.astype(float) for n in names], axis=1) if names else np.zeros((ds.sizes["sample"], 0))
    good = np.ones(ds.sizes["sample"], bool)
    blocks, phase, bps, prots = {}, {}, {}, {}
    for case in json.loads(ds.attrs["cases"]):
        for prot in json.loads(ds.attrs["protocols"]):
            tag = f"{case}_{prot}"
            prots[tag] = (case, prot)
            if f"phase_{tag}" not in ds:
                raise InputError("campaign", f"{tag} has a history of its own in every sample (a history campaign); "
                                             f"the fixed-protocol surrogate learns fixed protocols only")
            phase[tag] = ds[f"phase_{tag}"].values.astype(float)
            bps[tag] = ds[f"breakpoint_{tag}"].values.astype(int)
            good &= ds[f"status_{tag}"].values == "ok"
            for q in QUANTITIES:
                Y = ds[f"{q}_{tag}"].values.astype(float)
                good &= np.all(np.isfinite(Y), axis=1)
                blocks[(tag, q)] = Y
    return CurveSet(box, X[good], ds.sample.values[good], ds.split.values[good].astype(str),
                    {k: v[good] for k, v in blocks.items()}, phase, bps, prots, spec, ds.attrs["spec_hash"],
                    int((~good).sum()), fom_revision=int(ds.attrs.get("fom_revision", 1)))


#: spec keys that may differ between a campaign and one combined with it: the design
#: and its bookkeeping, not the FOM question (cases, protocols, grids, mesh, solver, box)
_DESIGN_KEYS = ("name", "samples", "sampler", "seed", "split", "design", "grown_from", "fields_samples",
                "fields_snapshots")


def _same_grid(a, b) -> bool:
    """Two reference time grids are the same up to round-off (``tolerances.grid_rtol``)."""
    rtol = tolerances.get().grid_rtol
    return a.shape == b.shape and bool(np.allclose(a, b, rtol=rtol, atol=rtol * float(np.max(np.abs(b), initial=0.0))))


def combine(base: CurveSet, *extra: CurveSet) -> CurveSet:
    """``base`` with the samples of ``extra`` appended, each keeping its split label (an
    enrichment campaign's are all training samples). Every campaign must answer the same
    FOM question on the same grids over the same box; the result keeps base's spec and
    hash (its validation and test splits are the held-out ones) and lists the others in
    ``added``. Inputs are never modified."""
    def question(cs):
        return {k: v for k, v in cs.spec.items() if k not in _DESIGN_KEYS}

    out = base
    for j, cs in enumerate(extra):
        where = f"dataset[{j + 1}] ({cs.spec.get('name')})"
        if cs.box.names != base.box.names or not (np.array_equal(cs.box.low, base.box.low)
                                                    and np.array_equal(cs.box.high, base.box.high)
                                                    and np.array_equal(cs.box.log, base.box.log)):
            raise InputError(where, "varies other quantities or over another box than the first campaign")
        q0, q1 = question(base), question(cs)
        if q0 != q1:
            diff = sorted(k for k in set(q0) | set(q1) if q0.get(k) != q1.get(k))
            raise InputError(where, f"is not the same FOM question as the first campaign (differs in {', '.join(diff)})")
        if cs.fom_revision != base.fom_revision:
            raise InputError(where, f"was made by FOM revision {cs.fom_revision}, the first campaign by "
                                    f"{base.fom_revision}: their solver defaults differ")
        if set(cs.blocks) != set(base.blocks) or any(
                not _same_grid(cs.phase[t], base.phase[t]) or not np.array_equal(cs.breakpoints[t], base.breakpoints[t])
                for t in base.phase):
            raise InputError(where, "has other output blocks or grids than the first campaign")
        out = dataclasses.replace(
            out, X=np.concatenate([out.X, cs.X]), sample=np.concatenate([out.sample, cs.sample]),
            split=np.concatenate([out.split, cs.split]),
            blocks={k: np.concatenate([v, cs.blocks[k]]) for k, v in out.blocks.items()},
            dropped=out.dropped + cs.dropped, added=out.added + ((cs.spec.get("name"), cs.spec_hash, int(cs.n)),))
    return out
