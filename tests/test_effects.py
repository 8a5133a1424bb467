"""Candidate physical effects for the discrepancy workflow (issue 8): each is off by
default (the paper's model is its zero setting) and has a test of its own physics."""
import numpy as np
import pytest

from oomech.fom import verification


def test_anisotropic_permeability_scales_the_consolidation_time():
    """Conductivity doubled along the column axis: Terzaghi with c_v doubled (series)."""
    iso = verification.terzaghi(nz=16, steps_per_ramp=20)
    aniso = verification.terzaghi(nz=16, steps_per_ramp=20, k_ratio=2.0)
    # the protocol is scaled with tau, so the run matches the series only if the FE
    # consolidates twice as fast: ignoring the ratio would load it at half the relative rate
    assert iso.passed and aniso.passed, aniso
    assert aniso.details["tau_s"] == pytest.approx(0.5 * iso.details["tau_s"])
    assert aniso.details["F_peak_fe"] == pytest.approx(iso.details["F_peak_fe"], rel=1e-3)   # similarity


def test_anisotropy_is_the_identity_at_ratio_one():
    from oomech.fom.simulate import simulate
    from oomech.fom import protocol
    p = protocol.Protocol("short", np.array([0.0, 2.0, 4.0]), np.array([0.0, 0.1, 0.1]))
    a = simulate("compression", p, {"k_ratio": 1.0}, mesh="xcoarse")
    b = simulate("compression", p, {"k_ratio": 1.0 + 1e-9}, mesh="xcoarse")
    c = simulate("compression", p, {"k_ratio": 3.0}, mesh="xcoarse")
    np.testing.assert_allclose(b.force.values, a.force.values, rtol=0, atol=1e-5 * a.force.values.max())
    assert np.max(np.abs(c.volume_zp.values - a.volume_zp.values)) > 1e-4     # it does act


def test_friction_jacobian_matches_finite_differences():
    from oomech.fom import solver
    from oomech.fom.parameters import Parameters
    from oomech.fom.simulate import relaxation_problem
    P = relaxation_problem("coarse", Parameters(mu_f=0.3, slip_reg=2e-8))
    st = solver.advance(P, P.initial_state(), (0.2, 0.6, 1.2))
    t = 2.0
    x = st.x.copy()
    # a trial configuration with slip relative to the state
    ev = P.evaluate(x, st, t)
    K = P.scatter.reduced(np.ones(P.spaces.n_dofs, dtype=bool)).matrix(ev.coo)
    d = np.random.default_rng(2).standard_normal(P.spaces.n_dofs)
    d[P.spaces.n_u:] *= 1e-3
    h = 1e-7
    fd = (P.evaluate(x + h * d, st, t, False).residual - P.evaluate(x - h * d, st, t, False).residual) / (2 * h)
    nu = P.spaces.n_u
    assert np.abs(fd[:nu] - (K @ d)[:nu]).max() / np.abs((K @ d)[:nu]).max() < 1e-5


def test_friction_dissipates_resists_expansion_and_vanishes_at_zero():
    from oomech.fom import protocol
    from oomech.fom.simulate import simulate
    p = protocol.Protocol("short", np.array([0.0, 3.0, 5.0]), np.array([0.0, 0.15, 0.15]))
    free = simulate("compression", p, {"mu_f": 0.0}, mesh="xcoarse")
    fric = simulate("compression", p, {"mu_f": 0.5}, mesh="xcoarse")
    assert np.all(free.friction_work_step.values == 0.0)
    W = fric.friction_work_step.values
    assert W[-1] > 0 and np.all(np.diff(W) >= -1e-12)            # dissipation, never negative
    # friction restrains the lateral expansion under the plate: a stiffer response
    assert fric.force_step.values.max() > free.force_step.values.max()
    ind = simulate("indentation", p, {"mu_f": 0.5}, mesh="xcoarse")
    assert ind.attrs["status"] == "ok" and ind.friction_work_step.values[-1] > 0


def _jacobian_error(params):
    from oomech.fom import solver
    from oomech.fom.parameters import Parameters
    from oomech.fom.simulate import relaxation_problem
    P = relaxation_problem("coarse", Parameters(params))
    st = solver.advance(P, P.initial_state(), (0.2, 0.6, 1.2))
    x = st.x + 0.05 * np.random.default_rng(4).standard_normal(P.spaces.n_dofs) * (np.arange(P.spaces.n_dofs) < P.spaces.n_u)
    ev = P.evaluate(x, st, 2.0)
    K = P.scatter.reduced(np.ones(P.spaces.n_dofs, dtype=bool)).matrix(ev.coo)
    d = np.random.default_rng(2).standard_normal(P.spaces.n_dofs)
    d[P.spaces.n_u:] *= 1e-3
    h = 1e-7
    fd = (P.evaluate(x + h * d, st, 2.0, False).residual - P.evaluate(x - h * d, st, 2.0, False).residual) / (2 * h)
    an = K @ d
    return np.abs(fd - an).max() / np.abs(an).max()


@pytest.mark.parametrize("params", [{"op_visc_modulus": 50.0, "op_visc_time": 3.0},
                                    {"damage_max": 0.4, "damage_energy": 200.0}])
def test_history_effects_have_consistent_tangents(params):
    assert _jacobian_error(params) < 1e-5


def test_maxwell_branch_relaxes_at_its_time_and_matches_the_hereditary_integral():
    """Homogeneous isochoric stretch: ramp, then hold. Held: Q decays exactly as e^{-t/tau};
    over the ramp the update converges at second order to the convolution integral."""
    from oomech.fom.ooplasm import MaxwellBranch, Ooplasm
    G, tau = 2.0, 0.7
    br = MaxwellBranch(G, tau)

    def F_of(t):
        lam = 1.0 + 0.3 * min(t, 1.0)
        return np.diag([lam, lam ** -0.5, lam ** -0.5])[None]

    def run(n):
        ts = np.linspace(0.0, 1.0, n + 1)
        Q, S = np.zeros((1, 3, 3)), np.zeros((1, 3, 3))
        for a, b in zip(ts[:-1], ts[1:]):
            _, _, Q, S = br.branch(F_of(b), Q, S, b - a)
        return Q[0, 0, 0], Q, S

    # reference: Q(1) = int_0^1 e^{-(1-s)/tau} dS/ds ds on a fine grid
    law = Ooplasm(G, 1.0)
    s = np.linspace(0.0, 1.0, 200001)
    S11 = np.array([np.linalg.solve(F_of(x)[0], law.deviatoric(F_of(x))[0][0])[0, 0] for x in s[::100]])
    sc = s[::100]
    dS = np.gradient(S11, sc)
    ref = np.trapezoid(np.exp(-(1.0 - sc) / tau) * dS, sc)
    errs = [abs(run(n)[0] - ref) for n in (10, 20, 40)]
    rate = np.polyfit(np.log([10, 20, 40]), np.log(errs), 1)[0]
    assert rate < -1.8, (errs, rate)
    # hold: exact exponential decay
    _, Q, S = run(40)
    Q2 = Q
    for _ in range(5):
        _, _, Q2, S = br.branch(F_of(1.0), Q2, S, 0.3)
    np.testing.assert_allclose(Q2, Q * np.exp(-1.5 / tau), rtol=1e-12)


def test_damage_softens_the_second_cycle_below_the_previous_maximum():
    from oomech.fom import protocol
    from oomech.fom.simulate import simulate
    t = np.array([0.0, 2.0, 4.0, 6.0, 8.0])
    p = protocol.Protocol("two cycles", t, np.array([0.0, 0.15, 0.0, 0.15, 0.0]))
    base = simulate("compression", p, {"nu": float("inf")}, mesh="xcoarse")
    dam = simulate("compression", p, {"nu": float("inf"), "damage_max": 0.5, "damage_energy": 300.0}, mesh="xcoarse")
    def at(ds, time):
        return float(np.interp(time, ds.step_time.values, ds.force_step.values))
    # elastic without damage: both cycles alike; with damage the reloading is softer
    # (measured on the coarse mesh: 1.20 % at the default steps, 1.22 % at ramp steps of
    # delta 0.0025, the old default steps of delta 0.02 overstated it, 4.0 %; on the
    # extra-coarse mesh run here 1.15 %)
    assert at(base, 5.0) == pytest.approx(at(base, 1.0), rel=1e-3)
    assert at(dam, 5.0) < (1.0 - 0.008) * at(dam, 1.0)
    assert at(dam, 2.0) < at(base, 2.0)              # softening in the first loading too
    zero = simulate("compression", p, {"nu": float("inf"), "damage_max": 0.0}, mesh="xcoarse")
    np.testing.assert_allclose(zero.force.values, base.force.values, rtol=1e-12, atol=1e-12)
