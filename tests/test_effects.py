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
