"""The discrete problem: consistent Jacobian, patch test, Newton's quadratic convergence."""
import dataclasses

import numpy as np
import pytest

from oomech import tolerances
from oomech.fom import mesh, problem, protocol, solver, spaces
from oomech.fom.parameters import Parameters


@pytest.fixture(scope="module")
def setup():
    from oomech.fom.simulate import relaxation_problem

    P = relaxation_problem("coarse")
    # a few converged steps: contact, flow, fibres relaxing
    st = solver.advance(P, P.initial_state(), (0.2, 0.6, 1.2))
    return P.spaces, P, st


def _blocks(S):
    return {"u": slice(0, S.n_u), "mu": slice(S.mu_offset, S.p_offset), "p": slice(S.p_offset, S.n_dofs)}


def test_jacobian_matches_finite_differences(setup):
    S, P, st = setup
    t = 2.0
    rng = np.random.default_rng(1)
    x = st.x.copy()
    ev = P.evaluate(x, st, t)
    assert ev.forces[0] > 0 and ev.viscous_ok
    K = P.scatter.reduced(np.ones(S.n_dofs, dtype=bool)).matrix(ev.coo)
    d = rng.standard_normal(S.n_dofs)
    d[S.n_u:] *= 1e-3                      # mu, p in MPa; u in um
    errs = []
    for h in (1e-6, 1e-7):
        fd = (P.evaluate(x + h * d, st, t, False).residual - P.evaluate(x - h * d, st, t, False).residual) / (2 * h)
        an = K @ d
        errs.append({k: np.abs(fd[s] - an[s]).max() / np.abs(an[s]).max() for k, s in _blocks(S).items()})
    for k in errs[1]:
        assert errs[1][k] < 1e-5, (k, errs)
    # the error is the FD truncation error: it falls like h^2 where it is not round-off
    assert errs[0]["u"] / errs[1]["u"] > 30


def test_patch_test_on_distorted_mesh():
    """Affine deformation u_r = a R, u_z = b Z of the ooplasm with the exact constant
    pressure p = kappa (J - 1): the residual at OP-interior dofs vanishes to round-off,
    on a mesh whose interior vertices are randomly displaced."""
    cm = mesh.build("compression", level="coarse")
    rng = np.random.default_rng(3)
    p = cm.p.copy()
    rad = np.hypot(*p)
    interior = (rad < cm.geometry.R_in - 1e-6) & (p[0] > 1e-9) & (p[1] > 1e-9)
    p[:, interior] += rng.uniform(-0.25, 0.25, (2, interior.sum())) * 3.0
    cmd = dataclasses.replace(cm, p=p)
    S = spaces.build_spaces(cmd)
    P = problem.CellProblem(S, Parameters(), 1.0, lambda t: ())
    a, b = 0.03, -0.05
    x = np.zeros(S.n_dofs)
    x[0:S.n_u:2] = a * S.node_xy[0]
    x[1:S.n_u:2] = b * S.node_xy[1]
    J = (1 + a) ** 2 * (1 + b)
    x[S.p_offset:] = P.ooplasm.kappa * (J - 1)
    st = P.initial_state()
    ev = P.evaluate(x, dataclasses.replace(st, x=x), 0.0)
    # dofs touched only by OP elements and not on the symmetry/axis boundaries
    op_nodes = np.unique(S.op.udofs // 2)
    zp_nodes = np.unique(S.zp.udofs // 2)
    nodes = np.setdiff1d(op_nodes, zp_nodes)
    nodes = nodes[(S.node_xy[0, nodes] > 1e-9) & (S.node_xy[1, nodes] > 1e-9)]
    ru = ev.residual[np.concatenate([2 * nodes, 2 * nodes + 1])]
    scale = np.abs(P.ooplasm.kappa * (J - 1)) * S.op.w.sum() ** (2 / 3)
    assert np.abs(ru).max() / scale < 1e-12
    assert np.abs(ev.residual[S.p_offset:]).max() < 1e-9 * S.op.w.sum()
    assert interior.sum() > 10


def test_rigid_translation_is_stress_free(setup):
    S, P, st = setup
    x = np.zeros(S.n_dofs)
    x[1:S.n_u:2] = -3.0                    # translate along the axis, away from the plate
    P0 = problem.CellProblem(S, Parameters(), 1.0, lambda t: ())
    ev = P0.evaluate(x, P0.initial_state(), 0.0)
    assert np.abs(ev.residual).max() < 1e-12


def test_newton_converges_quadratically(setup):
    S, P, st = setup
    with tolerances.override(newton_rtol=1e-9):         # iterate into the quadratic phase
        r = solver.newton(P, st, 2.0)
    assert r.converged
    res = np.array([h[0] / r.history[0][0] for h in r.history])
    # observed order of the last Newton steps, log(r_k+1/r_k) / log(r_k/r_k-1)
    k = len(res) - 1
    order = np.log(res[k] / res[k - 1]) / np.log(res[k - 1] / res[k - 2])
    assert order > 1.6, res
    assert res[-1] < 1e-8


def test_the_ramp_cap_doubles_on_slow_moving_segments_only():
    """Stepping.slow_rate / slow_factor (FOM revision 5): the relaxation's ramp (0.037 /s)
    keeps steps of delta <= max_delta_step, the cyclic legs (0.0014 /s) take twice that;
    slow_factor 1 (revision 4) steps both alike."""
    st = solver.Stepping()
    for prot, cap in ((protocol.relaxation(142.71), st.max_delta_step), (protocol.cyclic(142.71), 2 * st.max_delta_step)):
        seg = prot.segments()[0]
        rate = abs(prot(seg[1]) - prot(seg[0])) / (seg[1] - seg[0])
        t_new = solver._next_time(seg[0], seg, 1e9, prot, st)
        assert (t_new - seg[0]) * rate == pytest.approx(cap, rel=1e-9)
        old = solver._next_time(seg[0], seg, 1e9, prot, dataclasses.replace(st, slow_factor=1.0))
        assert (old - seg[0]) * rate == pytest.approx(st.max_delta_step, rel=1e-9)


def test_the_force_tolerance_is_bounded_by_the_peak_force():
    """Stepping.force_rtol (FOM revision 5): the local force tolerance is force_tol (0.5 uN)
    or 2 % of the largest force so far where smaller, never below force_tol_min; no
    force control without force_tol."""
    st = solver.Stepping()
    assert solver.force_tolerance(st, 100.0) == 0.5
    assert solver.force_tolerance(st, 5.0) == pytest.approx(0.1)
    assert solver.force_tolerance(st, 0.0) == st.force_tol_min == 0.01
    assert solver.force_tolerance(dataclasses.replace(st, force_rtol=None), 5.0) == 0.5
    assert solver.force_tolerance(dataclasses.replace(st, force_tol=2.0), 20.0) == pytest.approx(0.4)
    assert solver.force_tolerance(dataclasses.replace(st, force_tol=None), 1.0) == np.inf      # the control is off


def test_step_sequence_has_no_sliver_at_breakpoints():
    prot = protocol.relaxation(142.71, hold=10.0)
    st = solver.Stepping(max_delta_step=0.07)
    seg = prot.segments()[0]
    t, dts = 0.0, []
    while t < seg[1]:
        t_new = solver._next_time(t, seg, 1e9, prot, st)
        dts.append(t_new - t)
        t = t_new
    assert t == seg[1]
    assert min(dts) >= 0.5 * max(dts) - 1e-12           # the last two share the remainder
    assert max(dts) * (0.6 * 142.71 / seg[1]) / 142.71 <= 0.07 + 1e-12


def test_integrate_does_not_modify_its_inputs():
    from oomech.fom.simulate import obstacles, relaxation_problem

    P = relaxation_problem("coarse")
    before = P.obstacles_at
    prot = protocol.Protocol("short", np.array([0.0, 0.5]), np.array([0.0, 0.01]))
    tr = solver.integrate(P, prot, obstacles("compression", P.spaces.mesh.geometry))
    assert tr.status == "ok" and P.obstacles_at is before
    assert P.timers["constitutive"] > 0          # timing is still reported through the caller's object


def test_newton_skips_only_unneeded_jacobians_and_keeps_its_iterates(setup, monkeypatch):
    """Trial points predicted to converge are evaluated without the Jacobian; the
    iterates, the iteration count and the answer are those of Newton with every Jacobian."""
    S, P, st = setup
    calls = []
    evaluate = P.evaluate

    def counted(*args, jacobian=True, **kw):
        calls.append(jacobian)
        return evaluate(*args, jacobian=jacobian, **kw)

    monkeypatch.setattr(P, "evaluate", counted)
    with tolerances.override(newton_rtol=1e-9):
        lazy = solver.newton(P, st, 2.0)
        n_lazy = list(calls)
        calls.clear()
        monkeypatch.setattr(solver, "PREDICT_CONVERGED", 0.0)     # never predicted: always the Jacobian
        full = solver.newton(P, st, 2.0)
    assert lazy.converged and full.converged and lazy.iterations == full.iterations
    assert all(calls) and not all(n_lazy)       # the last trial went without its Jacobian
    assert np.max(np.abs(lazy.x - full.x)) <= 1e-9 * np.max(np.abs(full.x))
    np.testing.assert_allclose(lazy.evaluation.residual, full.evaluation.residual, rtol=0, atol=1e-9)


def test_predicted_residual_of_quadratic_convergence():
    assert solver.predicted_residual([1e4]) == np.inf
    assert solver.predicted_residual([1e2, 1e3]) == np.inf            # no decrease: no prediction
    # the ratio of the last two, squared, times the last: 1e8, 1e4 -> 1e4 (1e-4)^2
    assert solver.predicted_residual([1e8, 1e4]) == pytest.approx(1e-4)
    assert solver.predicted_residual([1e4, 1e2, 1.0]) == pytest.approx(1e-4)
