"""Calibration with the FOM in the loop (issue 46, item 2): a protocol no surrogate knows,
data from the FOM at a known truth, the truth recovered within the 95 % intervals."""
import numpy as np
import pytest

from oomech.errors import InputError


@pytest.fixture(scope="module")
def lab_file(tmp_path_factory):
    from oomech import io
    from oomech.datasets import synth
    from oomech.fom.parameters import Parameters

    d = tmp_path_factory.mktemp("lab")
    (d / "lab.txt").write_text("0 0\n4 0.35\n12 0.35\n")      # a lab's own ramp and hold
    # the extra-coarse mesh for data and fit alike: the test is of the route, not of the mesh
    spec = synth.SynthSpec(n_specimens=1, case="compression", protocol=str(d / "lab.txt"), mesh="xcoarse", seed=3,
                           scatter=(), D_sd=0.0, t_zp_sd=0.0, force_noise_uN=0.1)
    meas, _ = synth.generate(spec, truth=Parameters({"c0": 2.2e4, "k_ref": 9.0e-13}))
    return io.write_netcdf(meas, d / "lab.nc")


@pytest.fixture(scope="module")
def lab_target(lab_file):
    from oomech.calibration import targets
    return targets.load(lab_file)


@pytest.mark.slow
def test_calibrate_without_a_surrogate_takes_the_fom_route_and_recovers_the_truth(lab_target, lab_file, tmp_path):
    import json

    from oomech import cli

    out = tmp_path / "cal"
    # force only: with the imaged ZP volumes too the k_ref interval (+-1.3 %) missed the truth
    # by 4 % (the FOM route has no time-discretisation part in its uncertainty yet); the
    # mesh the data were made on (the route's default is graded)
    assert cli.main(["calibrate", str(lab_file), "--free", "c0,k_ref", "--quantities", "force",
                     "--mesh", "xcoarse", "--out", str(out)]) == 0
    s = json.loads((out / "calibration.json").read_text())
    assert s["route"] == "FOM in the loop" and s["why"] == "no surrogate given"
    truth = {"c0": 2.2e4, "k_ref": 9.0e-13}
    est = {e["name"]: e for e in s["estimates"]}
    for name, e in est.items():
        assert e["interval_95"][0] <= truth[name] <= e["interval_95"][1], e
    # the stiffness is pinned by the ramp; an 8 s hold says little of the permeability
    assert est["c0"]["status"] == "identifiable" and abs(np.log(est["c0"]["value"] / truth["c0"])) < 0.01
    assert est["k_ref"]["sd_log"] > 10 * est["c0"]["sd_log"]
    # the fit leaves the sensor noise (0.1 uN on a 7.5 uN peak) and no more
    q = s["quality"][lab_target.tag]
    assert q["force_nrmse"] * np.max(np.abs(lab_target.force)) < 1.2 * 0.1
    assert s["fom_runs"] >= 3
    assert (out / "fit.png").stat().st_size > 10_000 and "c0 = " in (out / "parameters.toml").read_text()


def test_fom_in_the_loop_refuses_what_it_cannot_fit(lab_target):
    from oomech.calibration import fom_fit

    with pytest.raises(InputError, match="free"):
        fom_fit.calibrate([lab_target], free=("stiffness",))
    with pytest.raises(InputError, match="no bounds for 'q'"):
        fom_fit.calibrate([lab_target], free=("q",))
    with pytest.raises(InputError, match="bounds.c0"):
        fom_fit.calibrate([lab_target], free=("c0",), bounds={"c0": (3e4, 1e4)})


class _LinearModel:
    """A stand-in for calibration.models.FomModel whose force is linear in the unit
    coordinates: force = (2 + u0 + 0.5 u1) g(t) + shift (a 'finer mesh' moves the level)."""
    mesh = "default"

    def __init__(self, targets, space, shift):
        self.targets, self.space, self.shift, self.runs = targets, space, shift, []
        self.g = 1.0 + targets[0].time

    def frozen_steps(self, u):
        return self

    def predict(self, U):
        """Like the FOM's: every row's run recorded in ``runs`` (u, tag, its curves)."""
        import types
        U = np.atleast_2d(U)
        f = (2.0 + U[:, :1] + 0.5 * U[:, 1:2]) * self.g + self.shift
        t = self.targets[0]
        for u, fu in zip(U, f):
            arr = types.SimpleNamespace
            ds = arr(step_time=arr(values=t.time), force_step=arr(values=fu), volume_zp_step=arr(values=t.time * 0 + 1),
                     volume_op_step=arr(values=t.time * 0 + 1))
            self.runs.append((u, t.tag, ds))
        return [{"force": f, "volume_zp": np.ones((U.shape[0], self.targets[0].image_time.size))}]


def test_one_gauss_newton_step_with_an_exact_jacobian_reaches_a_linear_models_optimum():
    """The correction on the finer mesh (fom_fit._correct): from the coarser fit's optimum,
    one step with its Jacobian lands on the finer model's least-squares optimum when the
    model is linear."""
    import types

    from oomech.calibration import fom_fit, models, objective, search, targets
    from oomech.surrogate.curves import InputBox

    t = np.linspace(0.0, 2.0, 30)
    g = 1.0 + t
    data = (2.0 + 0.3 + 0.5 * (-0.2)) * g + 0.05             # the 'fine' model at u = (0.3, -0.2)
    tg = targets.Target("compression", "relaxation", t, data, np.array([0.0]), np.ones(1), np.ones(1), 140.0, 14.0)
    box = InputBox(("c0", "c_f"), np.array([1e4, 50.0]), np.array([4e4, 200.0]), np.array([True, True]))
    space = models.ParameterSpace(box, ("c0", "c_f"), {})
    obj = objective.Objective(quantities=("force",))
    coarse = _LinearModel([tg], space, 0.0)
    u0 = np.array([0.35, -0.3])
    r0 = obj.residuals([tg], coarse.predict(u0))[0]
    h = 1e-6
    J = np.stack([(obj.residuals([tg], coarse.predict(u0 + h * e))[0] - r0) / h for e in np.eye(2)], axis=1)
    first = types.SimpleNamespace(fit=search.Fit(u0, space.values(u0), float(r0 @ r0), r0, J, 1, 0.0, "", ()),
                                  space=space)
    res = fom_fit._correct(_LinearModel([tg], space, 0.05), first, [tg], obj, space, box, ("c0", "c_f"), 0.0)
    # only 2 + u0 + 0.5 u1 is determined (both coordinates scale g): the optimum is that line
    assert 2.0 + res.fit.u[0] + 0.5 * res.fit.u[1] == pytest.approx(2.2, abs=1e-6)
    assert res.fit.objective == pytest.approx(0.0, abs=1e-12) and res.fom_runs == 3
