"""Design of experiments: seeded quasi-random samples (scipy.stats.qmc) and the split."""
from __future__ import annotations

import warnings

import numpy as np
from scipy.stats import qmc

SPLITS = ("train", "validation", "test")


def unit_samples(n: int, d: int, sampler: str, seed: int) -> np.ndarray:
    if d == 0:
        return np.zeros((n, 0))
    if sampler == "sobol":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)     # balance properties need 2^m points
            return qmc.Sobol(d, scramble=True, seed=seed).random(n)
    return qmc.LatinHypercube(d, seed=seed).random(n)


def design(spec) -> dict:
    """Sampled values of every varied quantity, name -> (samples,) array (SI / um); a
    listed design (``sampler = "listed"``) returns its own values."""
    if spec.sampler == "listed":
        return {name: np.array(vals, float) for name, vals in spec.design}
    X = from_unit(spec, unit_samples(spec.samples, len(spec.vary), spec.sampler, spec.seed))
    return {r.name: X[:, j] for j, r in enumerate(spec.vary)}


def from_unit(spec, U) -> np.ndarray:
    """(n, d) points of the unit cube -> physical values of the spec's varied quantities
    (log-uniform where the spec says log)."""
    U = np.atleast_2d(np.asarray(U, float))
    out = np.empty_like(U)
    for j, r in enumerate(spec.vary):
        if r.scale == "log":
            out[:, j] = np.exp(np.log(r.low) + U[:, j] * (np.log(r.high) - np.log(r.low)))
        else:
            out[:, j] = r.low + U[:, j] * (r.high - r.low)
    return out


def split(n: int, fractions, seed: int, blocks=()) -> np.ndarray:
    """Seeded assignment of samples to train / validation / test. ``blocks``: earlier
    sample counts of a grown campaign; the samples between them are split block by block
    (block j with seed + j), so the labels of the first block are those of ``split(b0)``."""
    if blocks:
        edges = [0, *blocks, n]
        return np.concatenate([_split(b - a, fractions, seed + j) for j, (a, b) in enumerate(zip(edges[:-1], edges[1:]))])
    return _split(n, fractions, seed)


def _split(n, fractions, seed):
    order = np.random.default_rng(seed + 7919).permutation(n)
    counts = np.floor(np.asarray(fractions) * n).astype(int)
    counts[0] += n - counts.sum()
    labels = np.empty(n, dtype=object)
    start = 0
    for name, c in zip(SPLITS, counts):
        labels[order[start:start + c]] = name
        start += c
    return labels.astype(str)
