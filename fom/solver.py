"""Newton's method with line search and adaptive backward-Euler time stepping.

Internal variables are committed only on converged steps; a step that fails (Newton
not converged, a local viscous update not converged, a non-finite residual) is cut and
retried; after ``max_cuts`` cuts the run stops with ``status = failed`` and keeps
everything that converged.

Linear solver: SuperLU with the COLAMD column ordering (scipy's default). Other
orderings were measured much slower on these saddle-point matrices, and the sparse
direct solve is robust for the indefinite [u, mu, p] system.
"""
from __future__ import annotations

import copy
import dataclasses
import logging
import time as _time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from oomech import tolerances
from oomech.errors import InputError
from oomech.fom.problem import CellProblem, State

# solver tables and the accurate integration (a light module of their own; re-exported)
from oomech.fom.solver_table import ACCURATE, SOLVER_RANGES, SOLVER_TOLERANCES, solver_settings  # noqa: F401
from oomech.threads import limited

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Stepping:
    """Adaptive time-step control (s, unless stated)."""

    #: largest change of delta per step on moving segments (0.02 before FOM revision 3,
    #: 0.005 before revision 4)
    max_delta_step: float = 0.0025
    #: 1/s: a moving segment whose |d delta / dt| is below this is slow, and its steps may
    #: change delta by ``slow_factor`` times ``max_delta_step`` (since FOM revision 5; 1:
    #: every segment alike). The time error per step falls with the loading rate: the
    #: paper's cyclic legs (0.0014 /s) keep 1 % of the peak force at twice the cap its
    #: fast ramps (0.037 /s) need (benchmarks/studies/ramp_cap_by_rate/)
    slow_rate: float = 0.005
    slow_factor: float = 2.0
    dt_hold_initial: float = 0.05    # first step after a change of direction / into a hold
    dt_max: float = 30.0
    growth: float = 1.5              # after an easy step (<= easy_iterations)
    easy_iterations: int = 6
    hard_iterations: int = 12        # shrink the next step after a step this hard
    cut: float = 0.25
    max_cuts: int = 10
    #: step-length floor (s): a step cut or shortened below it stops the run (failed, with
    #: what converged kept). Cuts from dt_hold_initial reach 4.8e-8 s after max_cuts, so
    #: the floor matters where tiny steps converge between failures (the cut count then
    #: restarts) and the step would otherwise shrink towards round-off
    dt_min: float = 1e-8
    blas_threads: int | None = 1     # BLAS threads while marching (oomech.threads; None: unchanged)
    #: local time-discretisation error control (None: off, the step follows the Newton
    #: iteration counts only; off before FOM revision 3): the largest estimated local
    #: error per step of the reaction force (uN) and of the ZP and OP volumes (V/V0); see
    #: :func:`local_error_ratio`
    force_tol: float | None = 0.5
    #: (5e-4 before FOM revision 5: the soft large corner's indentation hold, which this
    #: tolerance governs, was 1.04 % of its peak force off with it, 0.65 % with 2.5e-4)
    volume_tol: float | None = 2.5e-4
    #: the force tolerance is also at most this fraction of the largest reaction force
    #: reached so far in the run (None: off; off before FOM revision 5), and at least
    #: ``force_tol_min`` (uN): the accuracy is judged relative to the peak force, and 0.5 uN
    #: is 9-16 % of the 3-5.5 uN indentation peaks of the box's soft corners, where the
    #: absolute tolerance alone no longer controls anything. A bound on force_tol only (no
    #: force control without it). On the 17 converged references it takes no extra step
    #: (docs/studies/2026-12-25-slow-legs-and-small-forces.md)
    force_rtol: float | None = 0.02
    force_tol_min: float = 0.01
    #: converged steps rejected in a row by the error control before the run fails (a
    #: model whose estimate does not fall with the step, e.g. a too small reduced basis)
    max_rejections: int = 30
    #: failed step attempts (Newton or the fibre update not converged, each cut and tried
    #: again) in the whole run before it stops as failed, with what converged kept (None:
    #: no limit, only ``max_cuts`` in a row). For callers that try parameters far from any
    #: data (a fit's trial points): where the material softens, a run can fail, cut and
    #: creep on in tiny steps dozens of times, each failure 25 Newton iterations, before a
    #: step falls below ``dt_min``, and its curve ends early either way.
    max_failures: int | None = None


@dataclasses.dataclass
class NewtonResult:
    x: np.ndarray
    converged: bool
    iterations: int
    history: list          # (|R_u|, |R_q|) per iteration
    evaluation: object
    reason: str = ""
    timings: dict = dataclasses.field(default_factory=dict)
    #: the state the step started from (``integrate``: the BDF2 start state, or the last one)
    start: object = None


def linear_solve(K, b, permc_spec="MMD_AT_PLUS_A"):
    """Solve K x = b for the step's Jacobian.

    The matrix is symmetrically scaled to unit diagonal. Its blocks are quasi-definite
    (the u block positive, the mu and p blocks negative definite), so an LU without
    pivoting in a symmetric fill-reducing order is stable. ``permc_spec`` is SuperLU's
    column order: MMD on A^T + A by default (a third of the fill of COLAMD with partial
    pivoting), or NATURAL for a matrix already permuted (see :func:`solve_reduced`). One
    step of iterative refinement follows. If that factorisation breaks down, partial
    pivoting with COLAMD is the fallback.
    """
    K = sp.csc_matrix(K)
    d = 1.0 / np.sqrt(np.maximum(np.abs(K.diagonal()), 1e-300))
    cols = np.repeat(np.arange(K.shape[1]), np.diff(K.indptr))
    Ks = sp.csc_matrix((K.data * d[K.indices] * d[cols], K.indices, K.indptr), shape=K.shape)
    bs = d * b
    try:
        lu = spla.splu(Ks, permc_spec=permc_spec, diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
        y = lu.solve(bs)
        y += lu.solve(bs - Ks @ y)
        if np.all(np.isfinite(y)) and np.linalg.norm(Ks @ y - bs) <= 1e-6 * max(np.linalg.norm(bs), 1e-300):
            return d * y
    except RuntimeError:
        pass
    lu = spla.splu(Ks, permc_spec="COLAMD")
    y = lu.solve(bs)
    return d * y


def solve_reduced(pattern, coo_values, b):
    """Newton correction on the free dofs: the Jacobian assembled in the pattern's
    nested-dissection order when available (about 1.5x faster factorisations than MMD at
    5k dofs, benchmarks/fom_speed.py), else in the natural numbering with MMD."""
    order = pattern.order
    if order is None:
        return linear_solve(pattern.matrix(coo_values), b)
    x = np.empty_like(b)
    x[order] = linear_solve(pattern.permuted_matrix(coo_values), b[order], permc_spec="NATURAL")
    return x


#: a trial point whose extrapolated residual (quadratic convergence from the last two
#: iterations, in units of the tolerance) is below this is evaluated without the
#: Jacobian; if it then has not converged, the Jacobian is evaluated at it. Only the cost
#: depends on it: the iterates are the same (to the local fibre update's tolerance).
PREDICT_CONVERGED = 0.1


def predicted_residual(z) -> float:
    """The next residual, in units of the tolerance, extrapolated from the sequence ``z``
    of Newton residuals (same units) as if convergence were quadratic:
    z_(k+1) = z_k (z_k / z_(k-1))^2; infinite with fewer than two values or no decrease."""
    if len(z) < 2 or not 0.0 < z[-1] < z[-2]:
        return np.inf
    return z[-1] * (z[-1] / z[-2]) ** 2


def newton(problem: CellProblem, state: State, time: float, x0=None) -> NewtonResult:
    tol = tolerances.get()
    free = problem.free_mask(state)
    pattern = problem.scatter.reduced(free)
    sp = problem.spaces
    nu = sp.n_u
    x = (state.x if x0 is None else x0).copy()
    x[~free] = 0.0
    fu = free.copy()
    fu[nu:] = False
    fq = free.copy()
    fq[:nu] = False
    history = []
    z = []                 # residuals in units of the tolerance (the larger of u and q)
    t_eval = t_solve = 0.0

    def norms(ev):
        return (float(np.max(np.abs(ev.residual[fu]), initial=0.0)),
                float(np.max(np.abs(ev.residual[fq]), initial=0.0)))

    t0 = _time.perf_counter()
    ev = problem.evaluate(x, state, time)
    t_eval += _time.perf_counter() - t0
    for it in range(tol.newton_maxiter + 1):
        if not np.all(np.isfinite(ev.residual)):
            return NewtonResult(state.x, False, it, history, ev, "non-finite residual", {"evaluate": t_eval, "solve": t_solve})
        if not ev.viscous_ok:
            return NewtonResult(state.x, False, it, history, ev, "local viscous update did not converge", {"evaluate": t_eval, "solve": t_solve})
        ru, rq = norms(ev)
        history.append((ru, rq))
        if it == 0:
            # floors: the scales at which the absolute tolerances take over
            ref_u = tol.newton_atol_force / tol.newton_rtol
            ref_q = tol.newton_atol_volume / tol.newton_rtol
        ref_u, ref_q = max(ref_u, ev.scale_u), max(ref_q, ev.scale_q)
        thr_u = max(tol.newton_rtol * ref_u, tol.newton_atol_force)
        thr_q = max(tol.newton_rtol * ref_q, tol.newton_atol_volume)
        if ru <= thr_u and rq <= thr_q:
            return NewtonResult(x, True, it, history, ev, "", {"evaluate": t_eval, "solve": t_solve})
        if it == tol.newton_maxiter:
            break
        z.append(max(ru / thr_u, rq / thr_q))
        if ev.coo is None:
            # predicted to converge, but did not: the Jacobian at the same iterate
            t0 = _time.perf_counter()
            ev = problem.evaluate(x, state, time, s_guess=ev.s)
            t_eval += _time.perf_counter() - t0
        jacobian = predicted_residual(z) >= PREDICT_CONVERGED
        t0 = _time.perf_counter()
        try:
            dx_f = solve_reduced(pattern, ev.coo, -ev.residual[pattern.free])
        except RuntimeError as exc:
            return NewtonResult(state.x, False, it, history, ev, f"linear solve failed: {exc}", {"evaluate": t_eval, "solve": t_solve})
        t_solve += _time.perf_counter() - t0
        dx = np.zeros_like(x)
        dx[pattern.free] = dx_f
        merit0 = ru / ref_u + rq / ref_q
        # full Newton step unless it is unusable or clearly diverging; then backtrack
        alpha, best = 1.0, None
        t0 = _time.perf_counter()
        for k in range(tol.linesearch_max + 1):
            trial = problem.evaluate(x + alpha * dx, state, time, jacobian=jacobian, s_guess=ev.s)
            if np.all(np.isfinite(trial.residual)) and trial.viscous_ok:
                tu, tq = norms(trial)
                merit = tu / ref_u + tq / ref_q
                if best is None or merit < best[0]:
                    best = (merit, alpha, trial)
                limit = tol.linesearch_growth if k == 0 else 1.0 - 1e-4 * alpha
                if merit < limit * merit0:
                    break
            alpha *= 0.5
        if best is None:
            t_eval += _time.perf_counter() - t0
            return NewtonResult(state.x, False, it, history, ev, "no finite trial point in the line search",
                                {"evaluate": t_eval, "solve": t_solve})
        _, alpha, trial = best
        log.debug("newton it %d alpha %.3g", it, alpha)
        x = x + alpha * dx
        ev = trial
        t_eval += _time.perf_counter() - t0
    return NewtonResult(state.x, False, tol.newton_maxiter, history, ev,
                        f"Newton did not converge in {tol.newton_maxiter} iterations "
                        f"(|R_u| = {history[-1][0]:.3g}, |R_q| = {history[-1][1]:.3g})",
                        {"evaluate": t_eval, "solve": t_solve})


def advance(problem: CellProblem, state: State, times) -> State:
    """Converged Newton steps to each of ``times`` in turn; the state after the last."""
    for t in times:
        r = newton(problem, state, t)
        if not r.converged:
            raise RuntimeError(f"step to t = {t:g} s did not converge: {r.reason}")
        state = State(t, r.x, r.evaluation.s, r.evaluation.J, problem.contact_status(r.x, t), r.evaluation.extra)
    return state


@dataclasses.dataclass
class StepRecord:
    time: float
    delta: float
    forces: tuple
    volumes: list
    iterations: int
    dt: float
    outflow: float = 0.0       # fluid volume leaving the ZP over the step (µm³), from reactions
    x: np.ndarray | None = None
    friction_work: float = 0.0  # pJ dissipated by contact friction over the step


@dataclasses.dataclass
class Trajectory:
    records: list
    status: str
    reason: str
    n_cuts: int
    timings: dict
    final_state: State


#: damping of the rate extrapolation on holds (see :func:`predictor`)
HOLD_EXTRAPOLATION = 0.5


#: largest ratio of a step to the one before it that BDF2 takes (variable-step BDF2 is
#: zero-stable below 1 + sqrt(2)); a longer step is a backward-Euler step
BDF2_MAX_RATIO = 2.0


def bdf2_weights(omega: float) -> tuple:
    """(a, b, c) of variable-step BDF2 in backward-Euler form, omega = dt / previous dt:
    y* = a y_n - b y_(n-1), step dt_eff = c dt."""
    return (1.0 + omega) ** 2 / (1.0 + 2.0 * omega), omega ** 2 / (1.0 + 2.0 * omega), \
        (1.0 + omega) / (1.0 + 2.0 * omega)


def predictor(x, history, dt, moving):
    """Initial Newton iterate for a step of length dt from the converged state x.

    ``history`` holds (x, dt) of the previous converged steps of the same segment, the
    latest first. On moving segments: linear extrapolation in time (a quadratic one was
    measured worse: contact onset is not smooth). On holds the solution relaxes like a
    sum of decaying exponentials and the steps grow, so the last rate is extrapolated
    with a damping factor (:data:`HOLD_EXTRAPOLATION`; 0.5 measured best on the coarse
    compression relaxation: 5.02 -> 4.89 iterations per step). None (start from x) when
    nothing is known. Only the iteration count depends on it.
    """
    if not history:
        return None
    x1, h1 = history[0]
    if h1 <= 0:
        return None
    if moving:
        return x + dt / h1 * (x - x1)
    return x + HOLD_EXTRAPOLATION * dt / h1 * (x - x1)


def bisected(times) -> np.ndarray:
    """Step times with every step of ``times`` (increasing, after 0) split at its midpoint:
    the refinement of a time-step study (``simulate(..., step_times=bisected(t))``)."""
    t = np.concatenate([[0.0], np.asarray(times, float)])
    mid = 0.5 * (t[:-1] + t[1:])
    return np.column_stack([mid, t[1:]]).ravel()


def observed_order(y1, y2, y4) -> float:
    """log2(|y1 - y2| / |y2 - y4|) for responses on steps h, h/2, h/4 (refinement ratio 2);
    NaN when the differences do not shrink."""
    e1, e2 = float(np.linalg.norm(np.subtract(y1, y2))), float(np.linalg.norm(np.subtract(y2, y4)))
    if not (np.isfinite(e1) and np.isfinite(e2)) or e2 <= 0.0 or e2 >= e1:
        return float("nan")
    return float(np.log2(e1 / e2))


def richardson_factor(order: float) -> float:
    """2^p / (2^p - 1): the Richardson error of the coarser of two runs (ratio 2) is this
    times their difference."""
    return 2.0 ** order / (2.0 ** order - 1.0)


def local_error_ratio(values, times, t_next, value_next, tolerances) -> float:
    """Estimated local error of a backward-Euler step over its tolerance (max over outputs).

    ``values`` and ``times``: the outputs at the last two converged times of the segment
    (oldest first); the linear extrapolation through them predicts ``value_next`` at
    ``t_next``, and for backward Euler with that predictor the local error is
    dt / (dt + dt_prev) * (value_next - predicted) (the variable-step BDF1 estimate).
    NaN when fewer than two values are known."""
    if len(values) < 2:
        return float("nan")
    (y0, y1), (t0, t1) = (np.asarray(values[0], float), np.asarray(values[1], float)), times
    h0, h = t1 - t0, t_next - t1
    if h0 <= 0 or h <= 0:
        return float("nan")
    pred = y1 + h / h0 * (y1 - y0)
    err = h / (h + h0) * np.abs(np.asarray(value_next, float) - pred)
    return float(np.max(err / np.asarray(tolerances, float)))


def _next_time(t, seg, dt, protocol, stepping):
    t0, t1, moving = seg
    if moving:
        rate = abs(protocol.delta[np.searchsorted(protocol.times, t1)] - protocol(t0)) / (t1 - t0)
        cap = stepping.max_delta_step * (stepping.slow_factor if rate < stepping.slow_rate else 1.0)
        dt = min(dt, cap / rate)
    dt = min(dt, stepping.dt_max)
    remaining = t1 - t
    if remaining <= dt * (1.0 + 1e-9):
        return t1
    if remaining < 2.0 * dt:
        # split what is left into two equal steps: no sliver or stretched step at the
        # breakpoint (the end-of-ramp values would otherwise depend on it)
        return t + 0.5 * remaining
    return t + dt


def march(protocol, stepping: Stepping, attempt, accept, progress=None, step_times=None, max_wall=None,
          error=None):
    """The adaptive backward-Euler step control over a protocol, shared by the FOM and the
    POD-Galerkin ROM: each segment restarts with a small step after a start, reversal or
    hold; steps grow after easy convergence and shrink after hard; a failed step is cut
    (``stepping.cut``) up to ``stepping.max_cuts`` times in a row, then the run stops.

    ``attempt(t, t_next, moving, history) -> (converged, iterations, reason, result)`` tries
    one step; ``accept(t, t_next, result)`` commits a converged one and returns the unknowns
    before it, kept (with the step length, latest first, same segment only) in ``history``
    for the predictor. ``step_times`` replaces the step control by these times (each still
    cut on failure); ``max_wall`` (s) stops a run that takes longer. ``error(t_next,
    result, t_segment_start)`` (optional, ignored with ``step_times``): the step's estimated
    local error over its tolerance; a step above 1 is repeated with a shorter one, and the
    next step is limited to the length the estimate allows (error ~ dt^2). Returns (status,
    reason, number of cuts); what converged has been accepted.
    """
    with limited(stepping.blas_threads):
        return _march(protocol, stepping, attempt, accept, progress, step_times, max_wall, error)


def _error_factor(ratio):
    """Step-length factor for a local error ratio (error ~ dt^2, safety 0.9)."""
    return float(np.clip(0.9 / np.sqrt(ratio), 0.2, 4.0)) if ratio > 0 else 4.0


def _march(protocol, stepping, attempt, accept, progress, step_times, max_wall, error=None):
    n_cuts = 0
    status, reason = "ok", ""
    prev_dir = 0.0
    dt = stepping.dt_hold_initial
    wall0 = _time.perf_counter()
    for seg in protocol.segments():
        t0, t1, moving = seg
        eps = 1e-12 * max(1.0, t1)
        direction = np.sign(protocol(t1) - protocol(t0))
        if direction != prev_dir:
            # a start, a reversal or a hold: rates jump, so restart with a small step
            dt = stepping.dt_hold_initial
        prev_dir = direction
        fixed = None if step_times is None else [s for s in np.asarray(step_times, float) if t0 + eps < s <= t1 + eps]
        t = t0
        cuts_here = 0
        rejected_here = 0
        history = []
        while t < t1 - eps:
            if max_wall is not None and _time.perf_counter() - wall0 > max_wall:
                return "failed", f"at t = {t:.6g} s: wall-time budget of {max_wall:g} s exceeded", n_cuts
            t_next = _next_time(t, seg, dt, protocol, stepping)
            if fixed:
                nxt = next(s for s in fixed if s > t + eps)
                t_next = min(t_next, nxt) if cuts_here else nxt
            ok, its, why, result = attempt(t, t_next, moving, history)
            ratio = error(t_next, result, t0) if (ok and error is not None and step_times is None) else float("nan")
            if ok and ratio > 1.0:
                # a converged step whose local time error is above tolerance: shorter, no cut count
                rejected_here += 1
                if rejected_here > stepping.max_rejections:
                    return "failed", (f"at t = {t:.6g} s: the local time error stayed above its tolerance "
                                      f"in {stepping.max_rejections} ever shorter steps (last dt "
                                      f"{t_next - t:.3g} s, error ratio {ratio:.3g})"), n_cuts
                dt = (t_next - t) * _error_factor(ratio)
                if dt < stepping.dt_min:
                    return "failed", (f"at t = {t:.6g} s: the local time error needs steps below the "
                                      f"floor dt_min = {stepping.dt_min:g} s (error ratio {ratio:.3g})"), n_cuts
                continue
            if not ok:
                cuts_here += 1
                n_cuts += 1
                log.info("step to t=%.4g s failed (%s); cutting dt %.3g -> %.3g", t_next, why,
                         t_next - t, (t_next - t) * stepping.cut)
                if cuts_here > stepping.max_cuts:
                    return "failed", f"at t = {t:.6g} s: {why} after {stepping.max_cuts} step cuts", n_cuts
                if stepping.max_failures is not None and n_cuts > stepping.max_failures:
                    return "failed", (f"at t = {t:.6g} s: {why}; {n_cuts} failed steps in the run, more than "
                                      f"max_failures = {stepping.max_failures}"), n_cuts
                dt = (t_next - t) * stepping.cut
                if dt < stepping.dt_min:
                    return "failed", (f"at t = {t:.6g} s: {why}; the step was cut below the floor "
                                      f"dt_min = {stepping.dt_min:g} s"), n_cuts
                continue
            step_dt = t_next - t
            history = ([(accept(t, t_next, result), step_dt)] + history)[:2]
            if progress is not None:
                progress(t_next, protocol.duration, _time.perf_counter() - wall0)
            t = t_next
            cuts_here = 0
            rejected_here = 0
            if its <= stepping.easy_iterations:
                dt = step_dt * stepping.growth
            elif its >= stepping.hard_iterations:
                dt = step_dt * 0.7
            else:
                dt = step_dt
            if np.isfinite(ratio):
                dt = min(dt, step_dt * _error_factor(ratio))
    return status, reason, n_cuts


def force_tolerance(stepping: Stepping, peak: float) -> float:
    """The local force-error tolerance (uN) of a step after a largest |force| ``peak`` (uN):
    ``force_tol``, or ``force_rtol`` times the peak where that is smaller, but not below
    ``force_tol_min``; infinite when ``force_tol`` is off (the force control is off)."""
    if stepping.force_tol is None:
        return float(np.inf)
    ftol = stepping.force_tol
    if stepping.force_rtol is not None:
        ftol = min(ftol, max(stepping.force_rtol * peak, stepping.force_tol_min))
    return float(ftol)


def local_error_control(stepping: Stepping, records, observe):
    """The step-error estimate ``error(t_next, result, t_segment_start)`` of :func:`march`
    from ``stepping.force_tol`` (uN, reaction forces), ``force_rtol`` (of the largest
    force so far, see :func:`force_tolerance`) and ``volume_tol`` (V/V0 of ZP and OP), or
    None when force_tol and volume_tol are both unset. ``records``: the StepRecord list of
    the run (read when called); ``observe(result)`` -> (forces, volumes) of an attempted step."""
    if stepping.force_tol is None and stepping.volume_tol is None:
        return None
    vtol = np.inf if stepping.volume_tol is None else stepping.volume_tol
    peak, seen = 0.0, 0                   # the largest |force| of the first ``seen`` records

    def outputs(forces, volumes):          # reaction forces (uN) and V/V0 of ZP and OP
        return np.concatenate([np.atleast_1d(np.asarray(forces, float)), [v / v0 for v, v0 in volumes[:2]]])

    def error(t_next, res, t_seg):
        nonlocal peak, seen
        prev = [r for r in records[-2:] if r.time >= t_seg - 1e-12]
        for r in records[seen:]:
            peak = max(peak, float(np.max(np.abs(r.forces), initial=0.0)))
        seen = len(records)
        f = outputs(*observe(res))
        ftol = force_tolerance(stepping, peak)
        tol = np.concatenate([np.full(f.size - 2, ftol), [vtol, vtol]])
        return local_error_ratio([outputs(r.forces, r.volumes) for r in prev], tuple(r.time for r in prev),
                                 t_next, f, tol)

    return error


def integrate(problem: CellProblem, protocol, delta_to_obstacles, stepping: Stepping = Stepping(),
              keep_fields: bool = False, progress=None, step_times=None, max_wall=None) -> Trajectory:
    """Integrate the protocol; ``delta_to_obstacles(delta)`` places the rigid bodies.
    ``step_times``: march on these times instead of the adaptive control (see :func:`march`);
    ``max_wall`` (s, None: no limit): the run's wall-time budget, after which it stops as
    failed with what converged.

    Works on a shallow copy of ``problem`` (the caller's object is not modified; the
    copy shares its spaces, sparsity patterns and timers)."""
    problem = copy.copy(problem)
    problem.obstacles_at = lambda t: delta_to_obstacles(float(protocol(t)))
    state = problem.initial_state()
    state = dataclasses.replace(state, in_contact=problem.contact_status(state.x, 0.0))
    records = [StepRecord(0.0, 0.0, tuple(0.0 for _ in delta_to_obstacles(0.0)),
                          problem.volumes(state.x), 0, 0.0, 0.0, state.x.copy() if keep_fields else None)]
    timings = {"evaluate": 0.0, "solve": 0.0}
    bdf2 = tolerances.get().time_scheme == "bdf2"
    if bdf2 and (tolerances.get().viscous_substeps != 1 or getattr(problem, "op_visc", None) is not None):
        raise InputError("solver.time_scheme", "BDF2 needs one fibre update per step and no ooplasm viscous "
                                               "branch (its update is backward Euler only)")
    previous = {"state": None}            # the state before ``state``, same segment (BDF2)

    def stepping_state(t, t_next, history):
        """The state a step starts from: ``state`` itself (backward Euler), or with BDF2 and
        a previous step on this segment, the backward-Euler form of BDF2: internal
        variables and J at their BDF2 start values, time moved so the step is dt_eff."""
        if not (bdf2 and history and previous["state"] is not None):
            return state
        dt, h1 = t_next - t, history[0][1]
        omega = dt / h1
        if not 0.0 < omega <= BDF2_MAX_RATIO:
            return state
        a, b, c = bdf2_weights(omega)
        prev = previous["state"]
        return dataclasses.replace(state, time=t_next - c * dt, s=problem.zona.bdf2_start(state.s, prev.s, a, b),
                                   J=a * state.J - b * prev.J)

    def attempt(t, t_next, moving, history):
        x0 = predictor(state.x, history, t_next - t, moving)
        start = stepping_state(t, t_next, history)
        res = newton(problem, start, t_next, x0=x0)
        if not res.converged and x0 is not None:
            res = newton(problem, start, t_next)
        res.start = start
        for k in timings:
            timings[k] += res.timings.get(k, 0.0)
        return res.converged, res.iterations, res.reason, res

    def accept(t, t_next, res):
        nonlocal state
        ev = res.evaluation
        before = state
        outflow = problem.outflow(ev, before)
        if res.start is not before:
            # the reactions balance J - J* under BDF2; the step's own outflow balances J - J_n
            outflow -= float(np.sum(problem.spaces.zp.w * (res.start.J - before.J)))
        previous["state"] = before
        state = State(t_next, res.x, ev.s, ev.J, problem.contact_status(res.x, t_next), ev.extra)
        records.append(StepRecord(t_next, float(protocol(t_next)), ev.forces, problem.volumes(res.x),
                                  res.iterations, t_next - t, outflow, res.x.copy() if keep_fields else None,
                                  ev.friction_work))
        return before.x

    error = local_error_control(stepping, records, lambda res: (res.evaluation.forces, problem.volumes(res.x)))
    status, reason, n_cuts = march(protocol, stepping, attempt, accept, progress, step_times, max_wall,
                                   error=error)
    return Trajectory(records, status, reason, n_cuts, timings, state)
