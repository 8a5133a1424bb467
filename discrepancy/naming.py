"""Naming the missing effect: each candidate's signature, fitted with the baseline
parameters, scored by leave-one-protocol-out prediction and an information criterion
that counts autocorrelated residuals as fewer independent ones.

Linearised at the calibrated baseline theta: for candidate c,
    r ~ J_theta d + a S_c,
with r the weighted data-minus-model residuals of every (protocol, quantity) block
(Eq. 16 weights), J_theta the FOM's derivatives by the log baseline parameters, S_c the
FOM's change when the effect is switched on at its reference strength, and the strength
a within the candidate's bounds (``scipy.optimize.lsq_linear``). The baseline is the same
fit with a = 0. Leave-one-protocol-out: fit on the other protocols, predict the one left
out. The criterion is BIC-like with AR(1) effective sample sizes of the baseline
residuals: IC = N_eff log(SSR_w / N) + k log N_eff.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import lsq_linear

RIDGE = 1e-6
BOUND_TOL = 1e-3     # a strength this close (relative) to a non-zero bound counts as pinned there


@dataclasses.dataclass(frozen=True)
class Score:
    name: str
    strength: float
    delta: np.ndarray          # baseline parameter changes (log)
    ssr: float
    lopo: float
    ic: float
    at_bound: bool = False     # the fitted strength sits on an edge of the candidate's range


def _fit(r, J, S, rows, bounds):
    p = J.shape[1]
    A = J[rows] if S is None else np.column_stack([J[rows], S[rows]])
    k = A.shape[1]
    A = np.vstack([A, np.sqrt(RIDGE) * np.eye(k)])
    b = np.concatenate([r[rows], np.zeros(k)])
    lo = np.full(k, -np.inf)
    hi = np.full(k, np.inf)
    if S is not None:
        lo[p], hi[p] = bounds
    sol = lsq_linear(A, b, bounds=(lo, hi), method="bvls")
    x = sol.x
    return x[:p], (x[p] if S is not None else 0.0)


def score(name, r, J, S, block_protocol, n_eff_w, bounds=(0.0, 3.0)) -> Score:
    """r (N,), J (N, p), S (N,) or None; block_protocol (N,) protocol of each row."""
    all_rows = np.ones(r.size, bool)
    d, a = _fit(r, J, S, all_rows, bounds)
    res = r - J @ d - (a * S if S is not None else 0.0)
    lopo = 0.0
    for p in np.unique(block_protocol):
        out = block_protocol == p
        if out.all():
            continue
        dp, ap = _fit(r, J, S, ~out, bounds)
        pred = J[out] @ dp + (ap * S[out] if S is not None else 0.0)
        lopo += float(np.sum((r[out] - pred) ** 2))
    ssr_w = float(np.sum(n_eff_w * res ** 2))
    Ne = float(np.sum(n_eff_w))
    k = J.shape[1] + (S is not None)
    ic = Ne * np.log(max(ssr_w / Ne, 1e-300)) + k * np.log(max(Ne, 2.0))
    at_bound = S is not None and any(b != 0.0 and abs(a - b) <= BOUND_TOL * abs(b) for b in bounds)
    return Score(name, float(a), d, float(np.sum(res ** 2)), lopo, float(ic), bool(at_bound))


@dataclasses.dataclass(frozen=True)
class Decision:
    answer: str                 # the effect's name, "none needed" or "unexplained"
    reason: str
    scores: list


def decide(baseline: Score, scores: list, adequate: bool, min_dic: float = 10.0, min_gap_dic: float = 6.0,
           min_lopo_gain: float = 0.3, min_lopo_margin: float = 0.1) -> Decision:
    """Name the best candidate (lowest IC) only if it beats the baseline (dIC >= min_dic and
    its leave-one-protocol-out error at least min_lopo_gain lower) and the runner-up (dIC >=
    min_gap_dic and a leave-one-protocol-out error at least min_lopo_margin lower), at a
    strength inside its admissible range (one pinned at a bound answers "unexplained")."""
    ranked = sorted(scores, key=lambda s: s.ic)
    best = ranked[0]
    second = ranked[1] if len(ranked) > 1 else None
    dic = baseline.ic - best.ic
    gain = 1.0 - best.lopo / baseline.lopo if baseline.lopo > 0 else 0.0
    gap = (second.ic - best.ic) if second else np.inf
    gain2 = (1.0 - second.lopo / baseline.lopo) if second and baseline.lopo > 0 else -np.inf
    beats_second = second is None or best.lopo <= (1.0 - min_lopo_margin) * second.lopo
    why = (f"best {best.name}: dIC {dic:.1f} vs baseline, {gap:.1f} vs runner-up "
           f"{second.name if second else '-'}; leave-one-protocol-out error {-100 * gain:+.0f} % "
           f"(runner-up {-100 * max(gain2, -9.99):+.0f} %); strength {best.strength:.2f}")
    clears = dic >= min_dic and gain >= min_lopo_gain and gap >= min_gap_dic and beats_second \
        and abs(best.strength) > 1e-3
    if clears and best.at_bound:
        # the best fit wants the effect stronger than its admissible range: the candidate's
        # signature resembles the misfit, but not at a strength the effect can have
        return Decision("unexplained", f"the best candidate's strength is pinned at the edge of its range; {why}",
                        ranked)
    if clears:
        return Decision(best.name, why, ranked)
    if adequate:
        return Decision("none needed", "the baseline fits every protocol to the noise level; " + why, ranked)
    return Decision("unexplained", "no candidate explains the disagreement by the stated margins; " + why, ranked)
