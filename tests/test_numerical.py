"""The FOM's time-discretisation error and its effect on a calibration
(calibration.numerical): backward Euler converges at first order under bisection of every
step, which the Richardson estimate assumes; the estimate's linearised response to an error
is exact for an error that a parameter change would produce."""
import numpy as np
import pytest

from oomech.calibration import numerical
from oomech.fom import protocol
from oomech.fom.simulate import simulate
from oomech.fom.solver_table import FAST


def test_bisection_splits_every_step():
    np.testing.assert_allclose(numerical.bisected([1.0, 3.0]), [0.5, 1.0, 2.0, 3.0])


def test_observed_order_of_the_time_discretisation_on_the_coarse_relaxation():
    """Bisecting every step of the adaptive run of the fast integration (solver_table.FAST,
    the default before FOM revision 3): the differences shrink at an order of about 2/3
    (below backward Euler's formal 1; measured 0.67 and 0.65 from four levels), and the
    error is large against 0.2 uN sensor noise, which is why the calibration counts it."""
    prot = protocol.relaxation(141.0)
    base = simulate("compression", prot, mesh="coarse", solver=FAST)
    t = base.step_time.values[1:]
    half = simulate("compression", prot, mesh="coarse", step_times=numerical.bisected(t), solver=FAST)
    quarter = simulate("compression", prot, mesh="coarse", step_times=numerical.bisected(numerical.bisected(t)),
                       solver=FAST)

    def at_base(ds):
        return np.interp(t, ds.step_time.values, ds.force_step.values)
    order = numerical.observed_order(at_base(base), at_base(half), at_base(quarter))
    assert 0.55 < order < 0.8, order
    assert np.sqrt(np.mean((at_base(base) - at_base(half)) ** 2)) > 0.2      # uN


def test_observed_order_of_known_sequences():
    y = np.linspace(0.0, 1.0, 7)
    for p in (0.5, 1.0, 2.0):
        h = np.array([1.0, 0.5, 0.25]) ** p
        assert abs(numerical.observed_order(y + h[0], y + h[1], y + h[2]) - p) < 1e-12
    assert numerical.observed_order(y + 1.0, y + 0.5, y + 0.9) == numerical.MIN_ORDER   # no asymptotic rate


def test_the_shift_of_an_error_in_the_range_of_the_jacobian_is_that_parameter_change():
    rng = np.random.default_rng(0)
    J = rng.normal(size=(40, 3))
    lam = rng.uniform(0.5, 2.0, 40)
    a = np.array([0.1, -0.02, 0.3])
    np.testing.assert_allclose(numerical.linear_shift(J, lam, J @ a), a, rtol=1e-10)
    # an error orthogonal (in the weighted sense) to every column moves nothing
    e = rng.normal(size=40)
    e -= J @ numerical.linear_shift(J, lam, e)
    np.testing.assert_allclose(numerical.linear_shift(J, lam, e), 0.0, atol=1e-12)


def test_fibre_substeps_remove_most_of_the_hold_time_error():
    """The fibre update's stretch-ratio factor exp(-beta (1/s - 1)), lagged over a step,
    is what makes the early hold's time error large: with 8 sub-steps per step (each
    lagging it over dt/8) the force difference between the adaptive steps and their
    bisection, on the 10 Hz output over a 16 s ramp and 10 s hold, falls from 1.6 to
    0.24 uN RMS (measured; 9x on the full relaxation against a common reference). The
    lagged factor and these steps are solver_table.FAST's, the default before revision 3."""
    prot = protocol.relaxation(141.0, hold=10.0)
    rms = {}
    for m in (1, 8):
        tab = FAST | {"viscous_substeps": m}
        base = simulate("compression", prot, mesh="coarse", solver=tab)
        half = simulate("compression", prot, mesh="coarse", step_times=numerical.bisected(base.step_time.values[1:]),
                        solver=tab)
        assert base.attrs["viscous_substeps"] == m
        rms[m] = float(np.sqrt(np.mean((base.force.values - half.force.values) ** 2)))
    assert rms[1] > 0.5                       # uN: large against sensor noise
    assert rms[8] < rms[1] / 4, rms


def test_error_control_that_cannot_be_met_fails_and_keeps_what_converged():
    # a model whose error estimate does not fall with the step (here: always twice the
    # tolerance after t = 1 s) must fail with a reason, not shrink dt forever
    from oomech.fom import solver

    prot = protocol.Protocol("hold", np.array([0.0, 1.0, 3.0]), np.array([0.0, 0.2, 0.2]))
    accepted = []

    def attempt(t, t_next, moving, history):
        return True, 3, "", t_next

    def accept(t, t_next, result):
        accepted.append(t_next)
        return t_next

    def error(t_next, result, t_seg):
        return 2.0 if t_next > 1.0 + 1e-12 else 0.5

    st = solver.Stepping(max_rejections=7)
    status, reason, cuts = solver.march(prot, st, attempt, accept, error=error)
    assert status == "failed" and "7 ever shorter steps" in reason and cuts == 0
    assert accepted and abs(accepted[-1] - 1.0) < 1e-12         # the ramp converged and is kept
    ok = solver.march(prot, st, attempt, lambda t, tn, r: tn, error=lambda t, r, s: 0.5)
    assert ok[0] == "ok"


def _order_of_bisections(scheme):
    """Observed order (max norm, 10 Hz output past the ramp's end) of the force under two
    bisections of the adaptive grid of the paper's fibres, with elastic fibres (nu = inf):
    the 30 s hold is then a poroelastic consolidation, smooth in time. (On D = 141 um and a
    10 s hold a contact change in the hold costs BDF2 its order: 1.05 on the steps.)"""
    from oomech.fom.parameters import Parameters
    from oomech.fom.solver import bisected, observed_order

    base = protocol.relaxation(142.71)
    prot = protocol.Protocol("r", [0.0, base.times[1], base.times[1] + 30.0], base.delta)
    one = {"viscous_scheme": "implicit", "viscous_substeps": 1}
    grid = simulate("compression", prot, mesh="coarse", solver=FAST | one).step_time.values[1:]
    runs = []
    for _ in range(3):
        runs.append(simulate("compression", prot, Parameters({"nu": float("inf")}), mesh="coarse",
                             solver=one | {"time_scheme": scheme}, step_times=grid))
        grid = bisected(grid)
    t = runs[-1].time.values
    t = t[t > base.times[1] + 0.5]                     # past the ramp's end, a kink in time
    F = [np.interp(t, r.time.values, r.force.values) for r in runs]
    e = [np.max(np.abs(F[0] - F[1])), np.max(np.abs(F[1] - F[2]))]
    return float(np.log2(e[0] / e[1])), observed_order(*F)


@pytest.mark.slow
def test_bdf2_is_second_order_where_the_response_is_smooth():
    """BDF2's differences fall four-fold per bisection, backward Euler's two-fold
    (measured 3.83 against 1.93). With the paper's viscous fibres both are first order:
    families collapse in bursts (docs/studies/2026-12-22-fibre-scheme.md)."""
    p_max, p_l2 = _order_of_bisections("bdf2")
    assert p_max > 1.7 and p_l2 > 1.7
    p_max, p_l2 = _order_of_bisections("backward_euler")
    assert 0.8 < p_max < 1.2 and 0.8 < p_l2 < 1.2


def test_bdf2_refuses_fibre_substeps():
    from oomech.errors import InputError
    with pytest.raises(InputError, match="solver.viscous_substeps"):
        simulate("compression", mesh="coarse", solver={"time_scheme": "bdf2", "viscous_substeps": 2})
