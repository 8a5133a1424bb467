import numpy as np

from oomech.fom import barrier, permeability
from oomech.fom.parameters import Parameters


def test_holmes_mow_values_and_derivative():
    k = permeability.from_params(Parameters().solver())
    assert k(1.0) == k.k_ref == 6.6207e5
    J = np.linspace(0.2, 2.0, 50)
    val, dk = k.k_and_derivative(J)
    h = 1e-6
    np.testing.assert_allclose(dk, (k(J + h) - k(J - h)) / (2 * h), rtol=1e-6)
    # Eq. 14 by hand at J = 0.5
    x = (0.5 - 0.1) / 0.9
    assert k(0.5) == np.float64(6.6207e5 * x**0.7361 * np.exp(0.5 * 5.4603 * (0.25 - 1)))
    assert k(0.1) == 0.0 and k(0.05) == 0.0
    assert np.all(np.diff(val) > 0)


def test_barrier_zero_above_onset_c2_and_blows_up():
    phi, cU, xi = 0.1, 0.01645, 0.05
    onset = phi + xi * (1 - phi)
    J = np.array([onset + 1e-3, 0.5, 1.0, 3.0])
    U, dU, d2U = barrier.barrier(J, phi, cU, xi)
    assert np.all(U == 0) and np.all(dU == 0) and np.all(d2U == 0)
    e = 1e-7
    U, dU, d2U = barrier.barrier(np.array([onset - e]), phi, cU, xi)
    assert abs(U[0]) < 1e-15 and abs(dU[0]) < 1e-9 and abs(d2U[0]) < 1e-3
    Js = np.linspace(phi + 1e-3, onset - 1e-3, 40)
    U, dU, d2U = barrier.barrier(Js, phi, cU, xi)
    h = 1e-8
    np.testing.assert_allclose(dU, (barrier.barrier(Js + h, phi, cU, xi)[0] - barrier.barrier(Js - h, phi, cU, xi)[0]) / (2 * h), rtol=1e-5)
    np.testing.assert_allclose(d2U, (barrier.barrier(Js + h, phi, cU, xi)[1] - barrier.barrier(Js - h, phi, cU, xi)[1]) / (2 * h), rtol=1e-5)
    assert barrier.barrier(np.array([phi + 1e-9]), phi, cU, xi)[0][0] > 1e3 * cU
