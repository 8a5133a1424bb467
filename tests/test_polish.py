"""Gauss-Newton polish on the full model (calibration.verify.polish), on the analytic toy
response standing in for the FOM: it converges to the weighted least-squares optimum of
the likelihood the Laplace approximation describes, never accepts a step that raises
chi^2, and leaves its inputs alone."""
import numpy as np

from conftest import toy_response, toy_target
from oomech.calibration import objective, uncertainty
from oomech.calibration.verify import polish
from oomech.fom import protocol

LOG_BOX = {"c0": (1.0e4, 4.0e4), "k_ref": (3.0e-13, 1.2e-12)}
TRUTH = {"c0": 2.3e4, "k_ref": 5e-13}
D = 141.0


def physical(u):
    return {n: float(np.exp(np.log(lo) + 0.5 * (ui + 1.0) * (np.log(hi) - np.log(lo))))
            for ui, (n, (lo, hi)) in zip(u, LOG_BOX.items())}


class ToyFom:
    """The FomModel interface (targets, predict, with_exact_volumes) over the toy response."""

    def __init__(self, targets):
        self.targets = list(targets)
        self.n_evals = 0

    def with_exact_volumes(self):
        return self

    def predict(self, U):
        out = []
        for t in self.targets:
            prot = protocol.relaxation(t.D)
            rows = []
            for u in np.atleast_2d(U):
                self.n_evals += 1
                p = physical(u)
                F, _, _ = toy_response("relaxation", t.time, prot, p["c0"], p["k_ref"], t.D)
                _, vz, vo = toy_response("relaxation", t.image_time, prot, p["c0"], p["k_ref"], t.D)
                rows.append({"force": F, "volume_zp": vz, "volume_op": vo})
            out.append({q: np.stack([r[q] for r in rows]) for q in rows[0]})
        return out


def target(seed=1):
    return toy_target(D=D, seed=seed, truth=TRUTH, dt=0.5)


def first(pred):
    return [{q: v[0] for q, v in p.items()} for p in pred]


def test_polish_reaches_the_weighted_least_squares_optimum():
    from scipy.optimize import least_squares

    tg = target()
    fom = ToyFom([tg])
    ob = objective.Objective()
    u0 = np.array([0.35, -0.45])          # c0 +30 %, k_ref -20 % from the truth
    u0_copy = u0.copy()
    f0 = first(fom.predict(u0[None, :]))
    u, f, obj, steps, r, J = polish(fom, ob, u0, f0, steps=8, h=1e-3)
    np.testing.assert_array_equal(u0, u0_copy)                       # input untouched
    assert all(s["accepted"] for s in steps[:-1])
    assert all(s["chi2_after"] < s["chi2_before"] for s in steps if s["accepted"])
    assert obj < ob.value([tg], f0)
    # the reference: weighted least squares with the weights at the polished point
    lam = uncertainty.noise_model(r, ob, [tg]).row_weights

    def wres(v):
        return np.sqrt(lam) * ob.residuals([tg], fom.predict(v[None, :]))[0]
    ref = least_squares(wres, u, bounds=(-1, 1), xtol=1e-12, ftol=1e-14, gtol=1e-12)
    assert np.max(np.abs(u - ref.x)) < 2e-3, (u, ref.x)
    # and the truth is inside the Laplace interval of the FOM's own Jacobian
    lap = uncertainty.laplace(type("F", (), {"residuals": r, "jacobian": J})(), ob, [tg])
    ut = np.array([2 * (np.log(TRUTH[n]) - np.log(lo)) / (np.log(hi) - np.log(lo)) - 1
                   for n, (lo, hi) in LOG_BOX.items()])
    assert np.all(np.abs(u - ut) <= 3.0 * lap.sd_u), (u, ut, lap.sd_u)
    assert np.all(lap.sd_u < 0.05)


def test_polish_at_the_optimum_keeps_the_point():
    tg = target(seed=2)
    fom = ToyFom([tg])
    ob = objective.Objective()
    u, f, *_ = polish(fom, ob, np.zeros(2), first(fom.predict(np.zeros((1, 2)))), steps=8, h=1e-3)
    u2, f2, obj2, steps2, _, _ = polish(fom, ob, u, f, steps=3, h=1e-3)
    # from a converged point the chi^2 falls by less than the tolerance, or the step is refused
    assert len(steps2) == 1
    assert (not steps2[0]["accepted"]) or steps2[0]["chi2_before"] - steps2[0]["chi2_after"] < 0.1
    assert np.max(np.abs(u2 - u)) < 1e-3


class BiasedToy(ToyFom):
    """A 'surrogate' with the toy's shape but wrong parameters (c0 +8 %, k_ref -15 %)."""

    def predict(self, U):
        U = np.atleast_2d(U)
        shift = np.array([2 * np.log(1.08) / np.log(4.0), 2 * np.log(0.85) / np.log(4.0)])
        return super().predict(U + shift)


def test_corrected_surrogate_steps_reach_the_fom_optimum_not_the_surrogates():
    """First-order output space mapping: the biased surrogate proposes the steps, the FOM's
    residuals and Jacobian correct it, and the fixed point is the FOM's weighted optimum."""
    tg = target(seed=3)
    fom, sur = ToyFom([tg]), BiasedToy([tg])
    ob = objective.Objective()
    u0 = np.array([0.35, -0.45])
    u0_copy = u0.copy()
    u_gn, *_ = polish(fom, ob, u0, first(fom.predict(u0[None, :])), steps=10, h=1e-3)
    u, f, obj, steps, r, J = polish(fom, ob, u0, first(fom.predict(u0[None, :])), steps=10, h=1e-3, surrogate=sur)
    np.testing.assert_array_equal(u0, u0_copy)
    assert all(s["model"] == "corrected surrogate" for s in steps)
    assert np.max(np.abs(u - u_gn)) < 2e-3, (u, u_gn)
    # the surrogate's own optimum is elsewhere (by its bias), so the agreement is the correction's
    u_s, *_ = polish(sur, ob, u0, first(sur.predict(u0[None, :])), steps=10, h=1e-3)
    assert np.max(np.abs(u_s - u)) > 0.05


def test_the_calibration_report_states_the_steps_on_the_fom():
    from oomech.reports.calibration import markdown

    table = {"method": "m", "evaluations": 1, "seconds": {"search": 0.0, "uncertainty": 0.0, "verification": 0.0},
             "estimates": [], "rows": [], "refined": False, "refinement": [],
             "polish": [{"accepted": True, "chi2_before": 120.0, "chi2_after": 110.5, "model": "corrected surrogate"},
                        {"accepted": False, "chi2_before": 111.0, "model": "corrected surrogate"}]}
    md = markdown(table)
    assert "Steps on the FOM (corrected surrogate): 1, chi^2 120 -> 110.5" in md


def test_frozen_steps_march_on_the_steps_chosen_at_the_point():
    """FomModel.frozen_steps: runs at other parameters march on exactly the step times the
    adaptive control chose at u (so finite differences see no step-control jumps), and
    the copy shares no run log with the original. With the local-error control on, the
    adaptive steps depend on the parameters (without it, on this protocol, the Newton
    iteration counts alone choose the same 61 steps everywhere in the box)."""
    from oomech.calibration import models
    from oomech.surrogate import curves

    box = curves.InputBox(("c0", "k_ref", "D", "t_zp"), np.array([1.0e4, 3.0e-13, 130.0, 12.0]),
                          np.array([4.0e4, 1.2e-12, 160.0, 17.0]), np.array([True, True, False, False]))
    tg = target()
    space = models.ParameterSpace(box, ("c0", "k_ref"), {})
    fm = models.FomModel(box, [tg], space, mesh="coarse", imaging=False, solver={"force_tol": 0.5, "volume_tol": 5e-4})
    u = np.array([0.1, -0.2])
    frozen = fm.frozen_steps(u)
    adaptive_elsewhere = fm.simulate(np.array([0.6, 0.5]), tg).step_time.values
    frozen_elsewhere = frozen.simulate(np.array([0.6, 0.5]), tg).step_time.values
    np.testing.assert_array_equal(frozen_elsewhere, frozen.step_times[0])
    assert not np.array_equal(adaptive_elsewhere, frozen_elsewhere)      # the control would have chosen others
    assert len(fm.runs) == 1 and len(frozen.runs) == 1
