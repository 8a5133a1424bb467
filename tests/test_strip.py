import dataclasses

import numpy as np
import pytest

from oomech.fom import strip


@pytest.fixture(scope="module")
def result(law, params):
    th = {k: params[k] for k in ("theta_a", "theta_b", "gamma_1", "gamma_2")}
    return strip.strip_benchmark(law, th, stretch=1.2, n_layers=121, stretches=np.linspace(1.0, 1.3, 7))


def test_radial_fibres_analytic(law):
    # theta = 0: in-plane stretch does not load the fibres, sigma_rr = 0 gives
    # c1 (lr^2 - J^{-2 c2}) = 0 with J = lam^2 lr  =>  lr = lam^{-4 c2 / (2 + 2 c2)}
    lam = np.array([1.05, 1.2, 1.4])
    elastic = dataclasses.replace(law, c_fd=0.0)
    lr, J = strip.layer_response(elastic, np.zeros(3), lam)
    np.testing.assert_allclose(lr, lam ** (-4 * law.c2 / (2 + 2 * law.c2)), rtol=1e-11)


def test_strip_anchors(result):
    # material-point minimum; the paper's FE strip gives 62.29 deg
    assert 61.5 <= result.theta_min_deg <= 65.0
    assert result.J_int > 1 and result.J_ext > 1
    assert result.J_int == pytest.approx(1.33, abs=0.01)
    assert result.J_ext == pytest.approx(1.25, abs=0.01)
    assert result.valley_J < 1.0
    assert np.all(np.diff(result.volume) > 0)
    assert result.J_min <= result.J_theta.min() + 1e-12
