"""Fast subset of the FOM verification (the full sizes run in ``oomech verify``)."""
import numpy as np

from oomech.fom import analytic, protocol, verification
from oomech.fom.simulate import simulate


def test_terzaghi_consolidation_and_its_convergence():
    coarse = verification.terzaghi(nz=16, steps_per_ramp=20)
    finer = verification.terzaghi(nz=32, steps_per_ramp=40)
    assert coarse.passed and coarse.value < 0.03
    assert finer.value < 0.8 * coarse.value          # the error is discretisation error
    d = finer.details
    assert abs(d["F_end_fe"] / d["F_end_series"] - 1) < 2e-3    # drained limit H_A eps A


def test_series_solution_limits():
    """The series itself: zero at t = 0, drained value H_A U/H long after the ramp."""
    H, c_v, H_A = 10.0, 100.0, 2.0
    s = analytic.confined_compression_stress(np.array([0.0, 1e3]), H, c_v, H_A, rate=0.01, t_ramp=1.0)
    assert abs(s[0]) < 1e-12 and np.isclose(s[1], H_A * 0.01 / H, rtol=1e-10)


def test_hertz_contact_on_homogeneous_sphere():
    c = verification.hertz("default", delta=0.01, limit=0.08)
    assert c.passed, c
    assert 1.4 < c.details["exponent"] < 1.6


def test_linearised_moduli_match_the_law():
    """Uniaxial-strain stiffness of the ZP law at small strain equals H_A = lambda + 2 mu."""
    from oomech.fom import zona
    p = verification.elastic_isotropic()
    law = zona.from_params(p.solver())
    e = 1e-6
    F = np.diag([1.0, 1.0 + e, 1.0])[None]
    M = np.zeros((1, 2, 3)); M[..., 2] = 1.0
    S = law.stress(F, M, np.full(2, 0.5), np.ones((1, 2))).S[0, 1, 1]
    m = analytic.linearised_zp_moduli(p)
    assert np.isclose(S / e, m["H_A"] * 1e-6, rtol=1e-4)


def test_newton_order_and_scan_line():
    assert verification.newton_residuals("coarse").passed
    ds = simulate("compression", protocol.relaxation(142.71, hold=1.0), mesh="coarse", fields=True)
    c = verification.scan_line_check(ds)
    assert c.passed and c.details["reference_fraction"] > 0.4
    checks = {c.name: c for c in verification.relaxation_checks(ds)}
    assert checks["op_pressure_smooth"].passed and checks["op_pressure_smooth"].details["mean_pressure_MPa"] < 0
    assert checks["op_volume"].passed and checks["fluid_balance"].passed


def test_local_error_estimate_of_backward_euler_is_exact_for_a_parabola():
    """y = a t^2: backward Euler's local error over a step h is a h^2 (y(t+h) - y(t) - h y'(t+h)),
    which the predictor-based estimate recovers for unequal steps too."""
    from oomech.fom.solver import local_error_ratio
    a = 3.0
    for t0, t1, t2 in ((1.0, 1.5, 2.0), (0.2, 0.3, 0.7)):
        h = t2 - t1
        ratio = local_error_ratio([a * t0 ** 2, a * t1 ** 2], (t0, t1), t2, a * t2 ** 2, 1.0)
        # the estimate of the variable-step BDF1 local error: h/(h+h0) |y2 - p| = a h^2
        assert abs(ratio - a * h ** 2) < 1e-12, (ratio, a * h ** 2)
    assert np.isnan(local_error_ratio([1.0], (0.0,), 1.0, 2.0, 1.0))      # nothing to extrapolate


def test_time_error_control_meets_the_series_solution():
    """Terzaghi consolidation starts like sqrt(t), so its error sits in the first steps of
    the ramp: a small first step with the local-error control lets the steps grow only as
    the solution allows and cuts the error to the spatial one; the same small first step
    without the control leaves most of it."""
    from oomech.fom.solver import Stepping

    def controlled(tol):
        return lambda tr, tau: Stepping(max_delta_step=2e-4, slow_factor=1.0, dt_hold_initial=tr / 1000, dt_max=tau, force_tol=tol)
    fixed = verification.terzaghi(nz=32, steps_per_ramp=20)
    free = verification.terzaghi(nz=32, stepping=lambda tr, tau: Stepping(max_delta_step=2e-4, slow_factor=1.0, dt_hold_initial=tr / 1000,
                                                                            dt_max=tau))
    ctl = verification.terzaghi(nz=32, stepping=controlled(5e-6))
    assert ctl.value < 0.01 and ctl.value < 0.4 * fixed.value and ctl.value < 0.5 * free.value, \
        (ctl.value, fixed.value, free.value)
