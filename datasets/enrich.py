"""Adaptive enrichment of a campaign: new FOM samples where a score (e.g. a surrogate
ensemble's spread) is largest, or with a density that follows a weight (e.g. the
surrogate's predicted error), kept apart from each other and from the samples already run.

A space-filling design spends its samples uniformly, but a surrogate's largest errors
gather in part of the box (for the reference campaign: soft fibres, stiff dissipative
fibres; ``benchmarks/surrogate_error_map.py``), where its ensemble's spread is large too.
:func:`select` takes a large quasi-random candidate set and picks, greedily by score, the
candidates at least ``min_distance`` (in the unit cube of the spec's sampling coordinates,
log where the spec says log) from every picked one and every existing sample.
:func:`thin` keeps the candidates of the same quasi-random stream with a probability
proportional to a weight, so that the new samples fill the region where the weight is
high without piling onto its peak.
:func:`enriched_spec` turns the picks into a campaign spec with a listed design, all
training samples, and everything else the base campaign's, so that the enrichment's curves
answer the same FOM question and can be trained on beside it (``curves.combine``).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import tomllib

from oomech.datasets import sampling
from oomech.datasets.spec import dumps, parse
from oomech.errors import InputError


@dataclasses.dataclass(frozen=True)
class Selection:
    index: np.ndarray         # (k,) picked candidates, in the order picked
    score: np.ndarray         # (k,) their scores (weights, for :func:`thin`)
    skipped_close: int        # candidates passed over for lying too close


def to_unit(spec, X) -> np.ndarray:
    """(n, d) physical values of the spec's varied quantities -> the unit cube of its
    sampling coordinates (log where the spec says log)."""
    X = np.atleast_2d(np.asarray(X, float))
    out = np.empty_like(X)
    for j, r in enumerate(spec.vary):
        if r.scale == "log":
            out[:, j] = (np.log(X[:, j]) - np.log(r.low)) / (np.log(r.high) - np.log(r.low))
        else:
            out[:, j] = (X[:, j] - r.low) / (r.high - r.low)
    return out


def from_unit(spec, U) -> np.ndarray:
    """:func:`sampling.from_unit`, kept inside the box against the round-off of exp/log."""
    X = sampling.from_unit(spec, U)
    return np.clip(X, [r.low for r in spec.vary], [r.high for r in spec.vary])


def candidates(spec, n: int, seed: int) -> np.ndarray:
    """(n, d) physical candidates: a scrambled Sobol set over the spec's box."""
    if not 1 <= n <= 10_000_000:
        raise InputError("candidates", f"allowed range is [1, 10000000], got {n}")
    return from_unit(spec, sampling.unit_samples(n, len(spec.vary), "sobol", seed))


def _checked(U, score, k, min_distance, name="score"):
    U = np.asarray(U, float)
    score = np.asarray(score, float)
    if U.ndim != 2 or score.shape != (U.shape[0],):
        raise InputError(name, f"needs one value per candidate row, got {score.shape} for {U.shape}")
    if not np.all(np.isfinite(score)):
        raise InputError(name, "must be finite for every candidate")
    if not 1 <= k <= U.shape[0]:
        raise InputError("samples", f"allowed range is [1, {U.shape[0]}] (the candidates), got {k}")
    if not (np.isfinite(min_distance) and min_distance >= 0.0):
        raise InputError("min_distance", f"must be >= 0, got {min_distance}")
    return U, score


def _pick(U, order, k, min_distance, existing):
    """Walk the candidates in ``order``, keeping each one at least ``min_distance`` from
    the kept ones and from ``existing``; (kept indices, how many were passed over)."""
    d2 = min_distance ** 2
    near = np.zeros(U.shape[0], bool)
    if existing is not None and min_distance > 0.0:
        for row in np.asarray(existing, float).reshape(-1, U.shape[1]):
            near |= np.sum((U - row) ** 2, axis=1) < d2
    picked, skipped = [], 0
    for i in order:
        if len(picked) == k:
            break
        if near[i]:
            skipped += 1
            continue
        picked.append(i)
        if min_distance > 0.0:
            near |= np.sum((U - U[i]) ** 2, axis=1) < d2
    return np.array(picked, int), skipped


def select(U, score, k: int, min_distance: float = 0.0, existing=None) -> Selection:
    """Greedy pick of ``k`` rows of ``U`` (candidates in unit coordinates) by descending
    ``score``, each at least ``min_distance`` (Euclidean) from the picked ones and from
    ``existing`` (unit coordinates of samples already run). Inputs are never modified;
    fewer than ``k`` come back when the distance rule leaves too few."""
    U, score = _checked(U, score, k, min_distance)
    idx, skipped = _pick(U, np.argsort(-score, kind="stable"), k, min_distance, existing)
    return Selection(idx, score[idx], skipped)


def thin(U, weight, k: int, min_distance: float = 0.0, existing=None, seed: int = 0) -> Selection:
    """The first ``k`` rows of ``U`` (a quasi-random candidate stream, in its order) kept
    with probability ``weight / max(weight)`` (seeded draws) and at least
    ``min_distance`` from the kept ones and from ``existing``: samples with a density
    proportional to ``weight``, space-filling within it, rather than the greedy
    :func:`select`'s crowding where the score peaks. Inputs are never modified; fewer
    than ``k`` come back when too few candidates survive."""
    U, weight = _checked(U, weight, k, min_distance, "weight")
    if np.any(weight < 0.0) or not np.any(weight > 0.0):
        raise InputError("weight", "must be >= 0 everywhere and > 0 somewhere")
    keep = np.random.default_rng(seed).uniform(size=U.shape[0]) < weight / weight.max()
    idx, skipped = _pick(U, np.flatnonzero(keep), k, min_distance, existing)
    return Selection(idx, weight[idx], skipped)


def enriched_spec(spec, X, name: str | None = None):
    """A campaign spec of the samples ``X`` (n, d physical, in [vary] order): the base
    spec in everything that defines the FOM question (cases, protocols, grids, mesh,
    solver, steps, fixed values, the box), a listed design, every sample for training."""
    X = np.atleast_2d(np.asarray(X, float))
    if X.shape[1] != len(spec.vary):
        raise InputError("samples", f"need {len(spec.vary)} columns ({', '.join(r.name for r in spec.vary)}), got {X.shape[1]}")
    design = tuple((r.name, tuple(float(v) for v in X[:, j])) for j, r in enumerate(spec.vary))
    new = dataclasses.replace(spec, name=name or f"{spec.name}-enriched", samples=int(X.shape[0]), sampler="listed",
                              split=(1.0, 0.0, 0.0), grown_from=(), fields_samples=0, design=design)
    return parse(tomllib.loads(dumps(new)))          # validated like a file the user wrote
