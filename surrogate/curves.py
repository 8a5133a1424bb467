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

    def subset(self, mask) -> "CurveSet":
        mask = np.asarray(mask)
        return dataclasses.replace(self, X=self.X[mask], sample=self.sample[mask], split=self.split[mask],
                                   blocks={k: v[mask] for k, v in self.blocks.items()})

    def where(self, split: str) -> "CurveSet":
        return self.subset(self.split == split)

    @property
    def n(self) -> int:
        return self.X.shape[0]


def from_campaign(ds) -> CurveSet:
    """Learning arrays from a validated campaign Dataset (see :func:`oomech.datasets.store.open_campaign`)."""
    spec = json.loads(ds.attrs["spec"])
    vary = spec["vary"]
    names = tuple(v["name"] for v in vary)
    box = InputBox(names, np.array([v["low"] for v in vary], float), np.array([v["high"] for v in vary], float),
                   np.array([v["scale"] == "log" for v in vary], bool))
    X = np.stack([ds[f"param_{n}"].values.astype(float) for n in names], axis=1) if names else np.zeros((ds.sizes["sample"], 0))
    good = np.ones(ds.sizes["sample"], bool)
    blocks, phase, bps, prots = {}, {}, {}, {}
    for case in json.loads(ds.attrs["cases"]):
        for prot in json.loads(ds.attrs["protocols"]):
            tag = f"{case}_{prot}"
            prots[tag] = (case, prot)
            phase[tag] = ds[f"phase_{tag}"].values.astype(float)
            bps[tag] = ds[f"breakpoint_{tag}"].values.astype(int)
            good &= ds[f"status_{tag}"].values == "ok"
            for q in QUANTITIES:
                Y = ds[f"{q}_{tag}"].values.astype(float)
                good &= np.all(np.isfinite(Y), axis=1)
                blocks[(tag, q)] = Y
    return CurveSet(box, X[good], ds.sample.values[good], ds.split.values[good].astype(str),
                    {k: v[good] for k, v in blocks.items()}, phase, bps, prots, spec, ds.attrs["spec_hash"],
                    int((~good).sum()))
