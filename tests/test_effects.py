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
    a = simulate("compression", p, {"k_ratio": 1.0}, mesh="coarse")
    b = simulate("compression", p, {"k_ratio": 1.0 + 1e-9}, mesh="coarse")
    c = simulate("compression", p, {"k_ratio": 3.0}, mesh="coarse")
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
    free = simulate("compression", p, {"mu_f": 0.0}, mesh="coarse")
    fric = simulate("compression", p, {"mu_f": 0.5}, mesh="coarse")
    assert np.all(free.friction_work_step.values == 0.0)
    W = fric.friction_work_step.values
    assert W[-1] > 0 and np.all(np.diff(W) >= -1e-12)            # dissipation, never negative
    # friction restrains the lateral expansion under the plate: a stiffer response
    assert fric.force_step.values.max() > free.force_step.values.max()
    ind = simulate("indentation", p, {"mu_f": 0.5}, mesh="coarse")
    assert ind.attrs["status"] == "ok" and ind.friction_work_step.values[-1] > 0
