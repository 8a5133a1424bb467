"""Naming the missing effect: each candidate family fitted with the baseline parameters,
weighed by a likelihood-ratio test against the baseline, an information criterion between
candidates and leave-one-protocol-out prediction.

Linearised at the calibrated baseline theta: for candidate c at shape z (its time or energy
scale, log),
    r ~ J_theta d + a S_c(z),
with r the weighted data-minus-model residuals of every (protocol, quantity) block
(Eq. 16 weights), J_theta the FOM's derivatives by the log baseline parameters, S_c(z) the
FOM's change when the effect is switched on (piecewise linear in z between the FOM's
signatures at a few log-spaced shapes), and the strength a within the candidate's bounds
(``scipy.optimize.lsq_linear``). The baseline is the same fit with a = 0.

Evidence (:func:`weigh`), all on AR(1) effective sample sizes N_eff of the residuals of the
best-fitting model (common to every model, so that they compare):
- the likelihood ratio LR = N_eff log(SSR_0 / SSR_c), chi-squared with the candidate's extra
  parameters (strength and shapes) as degrees of freedom under "no effect", tested at the
  false-alarm rate alpha divided among the candidates (Bonferroni);
- IC = N_eff log(SSR / N_eff) + k log N_eff (BIC-like: the shape parameters are paid for);
- leave-one-protocol-out: fit on the other protocols, predict the one left out.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from scipy import stats
from scipy.optimize import brentq, lsq_linear

from oomech.calibration.uncertainty import lag1

RIDGE = 1e-6
BOUND_TOL = 1e-3     # a strength this close (relative) to a non-zero bound counts as pinned there
SHAPE_GRID = 16      # points per interval between two shape nodes in the interpolated search


@dataclasses.dataclass(frozen=True)
class Fit:
    """One model's linear fit to the residuals."""
    name: str
    strength: float
    delta: np.ndarray          # baseline parameter changes (log)
    residual: np.ndarray
    lopo: float                # leave-one-protocol-out squared error
    at_bound: bool = False     # the fitted strength sits on an edge of the candidate's range
    shape: float | None = None  # fitted shape (log), None for a candidate without one
    n_extra: int = 0           # parameters beyond the baseline's (strength + shapes)

    @property
    def ssr(self) -> float:
        return float(np.sum(self.residual ** 2))


@dataclasses.dataclass(frozen=True)
class Score:
    """A fit and its evidence against the baseline."""
    name: str
    strength: float
    delta: np.ndarray
    ssr: float
    lopo: float
    ic: float
    at_bound: bool = False
    shape: float | None = None
    n_extra: int = 0
    lr: float = 0.0            # likelihood-ratio statistic against the baseline
    p: float = 1.0             # its chi-squared tail probability
    explained: float = 1.0     # share of the baseline's misfit beyond the noise that it removes
    lopo_gain: float = 0.0     # the same for the leave-one-protocol-out error


def _solve(r, J, S, rows, bounds):
    p = J.shape[1]
    A = J[rows] if S is None else np.column_stack([J[rows], S[rows]])
    k = A.shape[1]
    A = np.vstack([A, np.sqrt(RIDGE) * np.eye(k)])
    b = np.concatenate([r[rows], np.zeros(k)])
    lo = np.full(k, -np.inf)
    hi = np.full(k, np.inf)
    if S is not None:
        lo[p], hi[p] = bounds
    x = lsq_linear(A, b, bounds=(lo, hi), method="bvls").x
    return x[:p], (x[p] if S is not None else 0.0)


def fit(name, r, J, S, block_protocol, bounds=(0.0, 3.0), shape=None, n_extra=None) -> Fit:
    """r (N,), J (N, p), S (N,) or None (the baseline); block_protocol (N,) the protocol
    of each row."""
    d, a = _solve(r, J, S, np.ones(r.size, bool), bounds)
    res = r - J @ d - (a * S if S is not None else 0.0)
    lopo = 0.0
    for p in np.unique(block_protocol):
        out = block_protocol == p
        if out.all():
            continue
        dp, ap = _solve(r, J, S, ~out, bounds)
        pred = J[out] @ dp + (ap * S[out] if S is not None else 0.0)
        lopo += float(np.sum((r[out] - pred) ** 2))
    at_bound = S is not None and any(b != 0.0 and abs(a - b) <= BOUND_TOL * abs(b) for b in bounds)
    if n_extra is None:
        n_extra = 0 if S is None else 1 + (shape is not None)
    return Fit(name, float(a), d, res, lopo, bool(at_bound), shape, n_extra)


def interpolate(nodes, z):
    """The signature at shape z, piecewise linear between the nodes [(z_i, S_i)] (sorted
    by z; z clipped to their span)."""
    zs = np.array([n[0] for n in nodes])
    if zs.size == 1:
        return nodes[0][1]
    z = float(np.clip(z, zs[0], zs[-1]))
    i = int(np.clip(np.searchsorted(zs, z) - 1, 0, zs.size - 2))
    w = (z - zs[i]) / (zs[i + 1] - zs[i])
    return (1.0 - w) * nodes[i][1] + w * nodes[i + 1][1]


def fit_family(name, r, J, nodes, block_protocol, bounds=(0.0, 3.0)) -> Fit:
    """The candidate at the shape that fits best: the strength fitted at every point of a
    grid over the nodes' span (SHAPE_GRID points per interval) on the interpolated
    signature; the best point's fit with its leave-one-protocol-out error."""
    nodes = sorted(nodes, key=lambda n: n[0])
    if len(nodes) == 1:
        return fit(name, r, J, nodes[0][1], block_protocol, bounds, shape=nodes[0][0], n_extra=2)
    zs = [n[0] for n in nodes]
    grid = np.unique(np.concatenate([np.linspace(a, b, SHAPE_GRID + 1) for a, b in zip(zs[:-1], zs[1:])]))
    rows = np.ones(r.size, bool)

    def ssr(z):
        S = interpolate(nodes, z)
        d, a = _solve(r, J, S, rows, bounds)
        return float(np.sum((r - J @ d - a * S) ** 2))
    z = float(grid[int(np.argmin([ssr(z) for z in grid]))])
    return fit(name, r, J, interpolate(nodes, z), block_protocol, bounds, shape=z, n_extra=2)


def ar1_weights(residual, blocks) -> np.ndarray:
    """Per row, (1 - rho) / (1 + rho) of its block's lag-1 autocorrelation rho (clipped to
    [0, 0.999]): the effective number of independent residuals per row. ``blocks``: the
    row count of each block, in order."""
    w, a = [], 0
    for n in blocks:
        rho = min(max(lag1(residual[a:a + n]), 0.0), 0.999)
        w.append(np.full(n, (1 - rho) / (1 + rho)))
        a += n
    return np.concatenate(w) if w else np.zeros(0)


def weigh(baseline: Fit, fits: list, blocks, noise=None):
    """Scores of the baseline and of every candidate fit. ``blocks``: row counts of the
    residual blocks; ``noise`` (N,): each row's expected squared noise (weighted units;
    NaN where unknown, e.g. image volumes), for the share of the misfit explained."""
    best = min([baseline] + list(fits), key=lambda f: f.ssr)
    w = ar1_weights(best.residual, blocks)
    Ne = max(float(np.sum(w)), 2.0)
    known = np.isfinite(noise) if noise is not None else np.zeros(baseline.residual.size, bool)
    noise_ss = float(np.sum(noise[known])) if known.any() else 0.0

    J_cols = baseline.delta.size

    def ic(f):
        ssr_w = float(np.sum(w * f.residual ** 2))
        return Ne * np.log(max(ssr_w / Ne, 1e-300)) + (J_cols + f.n_extra) * np.log(Ne)
    excess0 = float(np.sum(baseline.residual[known] ** 2)) - noise_ss
    # within two standard deviations of the noise's chi-squared sum counts as no misfit left
    allowance = 2.0 * np.sqrt(2.0 * np.sum(noise[known] ** 2)) if known.any() else 0.0

    def score(f) -> Score:
        lr = Ne * np.log(max(np.sum(w * baseline.residual ** 2), 1e-300) / max(np.sum(w * f.residual ** 2), 1e-300))
        lr = max(float(lr), 0.0)
        p = float(stats.chi2.sf(lr, f.n_extra)) if f.n_extra else 1.0
        explained = _share(float(np.sum(f.residual[known] ** 2)), excess0, noise_ss, allowance)
        gain = _share(f.lopo, baseline.lopo - noise_ss, noise_ss, allowance)
        return Score(f.name, f.strength, f.delta, f.ssr, f.lopo, float(ic(f)), f.at_bound, f.shape, f.n_extra,
                     lr, p, float(explained), float(gain))
    return score(baseline), [score(f) for f in fits], {"n_eff": Ne, "n": int(baseline.residual.size),
                                                         "weights_from": best.name}


def detectable(J, S, residual, blocks, df: int, level: float, power: float = 0.9) -> float:
    """The smallest strength (a multiple of the signature ``S``'s) at which the likelihood-
    ratio test at ``level`` flags an effect of signature S in ``power`` of noise draws,
    linearised: after the baseline's refit the effect leaves a S_perp (S without its least-
    squares part in the span of J), and LR is then noncentral chi-squared with ``df``
    degrees of freedom and noncentrality N_eff a^2 |S_perp|_w^2 / |residual|_w^2 (the
    statistic of :func:`weigh`, on the AR(1) weights w of ``residual``, the noise's
    stand-in). A necessary condition of naming, not a sufficient one (the naming also asks
    for a margin over the other candidates). inf where S lies in the span of J."""
    S = np.asarray(S, float)
    if J.shape[1]:
        S = S - J @ np.linalg.lstsq(J, S, rcond=None)[0]
    w = ar1_weights(residual, blocks)
    Ne = max(float(np.sum(w)), 2.0)
    per_unit = Ne * float(np.sum(w * S ** 2)) / max(float(np.sum(w * residual ** 2)), 1e-300)
    if per_unit <= 1e-12:
        return float("inf")
    crit = stats.chi2.isf(level, df)
    hi = 1.0
    while stats.ncx2.sf(crit, df, hi) < power:
        hi *= 2.0
    lam = brentq(lambda nc: stats.ncx2.sf(crit, df, nc) - power, 0.0, hi)
    return float(np.sqrt(lam / per_unit))


def _share(ss, excess0, noise_ss, allowance) -> float:
    """The share of the baseline's squared misfit beyond the noise (``excess0``) that a
    model with squared error ``ss`` removes (1 where what is left is within the noise;
    NaN where the baseline's own is, as there is nothing to explain)."""
    if excess0 <= allowance:
        return float("nan")           # nothing beyond the noise to explain
    excess = ss - noise_ss
    if excess <= allowance:
        return 1.0
    return 1.0 - excess / excess0


def whiteness(residual, blocks, kinds=None, min_rows: int = 20):
    """Lag-1 test of each block with at least ``min_rows`` rows (only those of kind
    "force" where ``kinds`` is given): z = rho sqrt(n), one-sided normal tail p (white
    residuals: rho ~ N(0, 1/n)). Returns [(block index, rho, p)]."""
    out, a = [], 0
    for i, n in enumerate(blocks):
        if n >= min_rows and (kinds is None or kinds[i] == "force"):
            rho = lag1(residual[a:a + n])
            out.append((i, rho, float(stats.norm.sf(rho * np.sqrt(n)))))
        a += n
    return out


@dataclasses.dataclass(frozen=True)
class Decision:
    answer: str                 # the effect's name, "ambiguous: X or Y", "none needed" or "unexplained"
    reason: str
    scores: list                # candidates, lowest IC first
    evidence: dict              # the numbers behind the answer
    named: tuple = ()           # the candidate(s) the answer names (two when ambiguous)


def decide(baseline: Score, scores: list, white: list = (), alpha: float = 0.01, min_gap_ic: float = 6.0,
           min_lopo_gain: float = 0.3, min_explained: float = 0.75) -> Decision:
    """The answer from the evidence.

    A candidate is *significant* where its likelihood ratio against the baseline has a
    chi-squared tail below alpha / (number of candidates); *admissible* where, besides, its
    strength is inside its range (not pinned at a non-zero bound), it removes at least
    ``min_explained`` of the baseline's misfit beyond the noise (or leaves none beyond it)
    and its leave-one-protocol-out error is at least ``min_lopo_gain`` lower.
    - no significant candidate: "none needed" if the baseline's force residuals pass the
      lag-1 whiteness test ``white`` at alpha (Bonferroni over the blocks), else "unexplained";
    - significant ones, none admissible: "unexplained";
    - the admissible candidate with the lowest IC is named, unless another admissible one
      is within ``min_gap_ic`` of it: "ambiguous: X or Y".
    """
    ranked = sorted(scores, key=lambda s: s.ic)
    m = max(len(scores), 1)
    level = alpha / m
    sig = [s for s in ranked if s.p < level and abs(s.strength) > 1e-3]
    admissible = [s for s in sig if not s.at_bound and not s.explained < min_explained
                  and not s.lopo_gain < min_lopo_gain]         # NaN (nothing to explain) passes
    is_sig, is_adm = {s.name for s in sig}, {s.name for s in admissible}
    evidence = {"alpha": alpha, "level_per_candidate": level,
                "candidates": [{"name": s.name, "lr": s.lr, "p": s.p, "dic": baseline.ic - s.ic,
                                "explained": s.explained, "lopo_gain": s.lopo_gain, "at_bound": s.at_bound,
                                "significant": s.name in is_sig, "admissible": s.name in is_adm} for s in ranked]}

    def line(s):
        head = f"{s.name}: LR {s.lr:.1f} (p {s.p:.2g}), dIC {baseline.ic - s.ic:+.1f}"
        if np.isnan(s.explained):
            return head + " (the baseline's misfit is within the noise)"
        return (head + f", explains {100 * s.explained:.0f} % of the misfit beyond the noise, leave-one-protocol-out "
                f"error {-100 * s.lopo_gain:+.0f} % of its excess")
    top = line(ranked[0]) if ranked else "no candidates"
    if not sig:
        wl = alpha / max(len(white), 1)
        structured = [(i, rho, p) for i, rho, p in white if p < wl]
        evidence["whiteness"] = [{"block": i, "lag1": rho, "p": p} for i, rho, p in white]
        evidence["whiteness_level"] = wl
        if structured:
            i, rho, p = min(structured, key=lambda x: x[2])
            return Decision("unexplained", f"no candidate is significant at {level:.2g}, but the baseline's residuals "
                            f"are correlated (block {i}: lag-1 {rho:.2f}, p {p:.2g} < {wl:.2g}); best {top}",
                            ranked, evidence)
        return Decision("none needed", f"no candidate is significant at {level:.2g} and the baseline's force "
                        f"residuals are white at {wl:.2g}; best {top}", ranked, evidence)
    if not admissible:
        s = sig[0]
        short = f"it explains only {100 * s.explained:.0f} % of the misfit beyond the noise"
        why = ("its strength is pinned at the edge of its range" if s.at_bound else
               short if s.explained < min_explained else "it does not predict the protocols left out")

        return Decision("unexplained", f"the best significant candidate is no explanation: {why}; {line(s)}",
                        ranked, evidence)
    best = admissible[0]
    rivals = [s for s in admissible[1:] if s.ic - best.ic < min_gap_ic]
    if rivals:
        r = rivals[0]
        return Decision(f"ambiguous: {best.name} or {r.name}",
                        f"both explain the data, IC {r.ic - best.ic:.1f} apart (< {min_gap_ic:g}); {line(best)}; "
                        f"{line(r)}", ranked, evidence, (best.name, r.name))
    runner = next((s for s in ranked if s is not best), None)
    gap = f"; runner-up {runner.name} IC {runner.ic - best.ic:+.1f}" if runner else ""
    return Decision(best.name, line(best) + gap, ranked, evidence, (best.name,))
