import numpy as np

from oomech.fom import ooplasm
from oomech.fom.tensors import det3
from oomech.fom.parameters import Parameters
from conftest import complex_step as _cs, fd_tangent, rel


def _F(n=15, seed=0):
    rng = np.random.default_rng(seed)
    return np.eye(3) + 0.2 * rng.standard_normal((n, 3, 3))


def test_deviatoric_stress_and_tangent():
    op = ooplasm.from_params(Parameters(c_op=3.0).solver())
    F = _F()
    P, A = op.deviatoric(F)
    assert rel(P, _cs(op.energy_iso, F)) < 1e-10
    assert rel(A, fd_tangent(lambda G: op.deviatoric(G)[0], F)) < 1e-6
    # isochoric: invariant under dilatation of F
    np.testing.assert_allclose(op.energy_iso(1.3 * F), op.energy_iso(F), rtol=1e-12)


def test_pressure_terms_and_elimination_recover_eq15():
    op = ooplasm.from_params(Parameters().solver())
    F = np.eye(3) + 1e-3 * np.random.default_rng(1).standard_normal((10, 3, 3))
    J = np.linalg.det(F)
    p = op.kappa * (J - 1.0)
    Pv, Av = op.pressure_stress(F, p)
    assert rel(Av, fd_tangent(lambda G: op.pressure_stress(G, p)[0], F)) < 1e-6
    Pd, _ = op.deviatoric(F)
    assert rel(Pd + Pv, _cs(op.energy, F)) < 1e-9
    r, dr_dF, dr_dp = op.constraint(F, p)
    assert np.abs(r).max() < 1e-12
    assert rel(dr_dF, _cs(det3, F)) < 1e-10
    assert dr_dp == -1.0 / op.kappa
