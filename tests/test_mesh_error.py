"""The mesh part of the calibration's numerical uncertainty (calibration.numerical.
mesh_discretisation): the FOM at the estimate on its mesh and on the next finer one, on
the same steps; the difference of the residuals, its linearised effect on the estimate,
and how it enters the parameters' uncertainty."""
import types
from pathlib import Path

import numpy as np
import pytest

from oomech.errors import InputError

BOX_NAMES = ("c0", "k_ref", "D", "t_zp")


def test_the_next_level_and_the_finest_refused():
    from oomech.fom import mesh
    assert mesh.finer("coarse") == "default" and mesh.finer("default") == "fine"
    for bad in ("fine", "medium"):
        with pytest.raises(InputError, match="mesh") as e:
            mesh.finer(bad)
        assert e.value.field == "mesh" and "coarse, default" in str(e.value)


@pytest.fixture(scope="module")
def short_case(tmp_path_factory):
    """A short compression relaxation (ramp 1.5 s to 0.3, hold to 3 s) as a measurement,
    the FOM on the extra-coarse mesh over a (c0, k_ref) box (the mechanism, not the mesh, is
    under test: the cheapest pair of levels)."""
    from oomech.calibration import models, targets
    from oomech.surrogate import curves

    d = tmp_path_factory.mktemp("short")
    (d / "relax.txt").write_text("0 0\n1.5 0.3\n3 0.3\n")
    t = np.linspace(0.0, 3.0, 31)
    ti = np.array([0.0, 1.0, 1.5, 2.0, 3.0])
    tg = targets.Target("compression", str(d / "relax.txt"), t, 3.5 * np.minimum(t / 1.5, 1.0), ti,
                        1.0 - 0.1 * np.minimum(ti / 1.5, 1.0), np.ones(ti.size), 142.71, 14.43)
    box = curves.InputBox(BOX_NAMES, np.array([1.0e4, 3.0e-13, 130.0, 12.0]),
                          np.array([4.0e4, 1.2e-12, 160.0, 17.0]), np.array([True, True, False, False]))
    space = models.ParameterSpace(box, ("c0", "k_ref"), {})
    return tg, models.FomModel(box, [tg], space, mesh="xcoarse", imaging=False)


def test_mesh_error_is_the_two_grid_difference_on_the_same_steps(short_case):
    """The error is the extra-coarse residuals minus those of the coarse mesh marched on the
    extra-coarse run's own steps (computed here by hand with simulate); the shift is the
    weighted least-squares response to it; the model it was given is left as it was."""
    from oomech.calibration import numerical, objective
    from oomech.fom import mesh as mesh_mod, protocol
    from oomech.fom.parameters import Parameters
    from oomech.fom.simulate import simulate

    tg, fm = short_case
    ob = objective.Objective()
    u = np.array([0.2, -0.3])
    n = tg.time.size + tg.image_time.size
    J = np.random.default_rng(0).normal(size=(n, 2))
    w = np.linspace(0.5, 1.5, n)
    res = numerical.mesh_discretisation(fm, ob, u, J, w)
    assert (res.mesh, res.finer) == ("xcoarse", "coarse")
    assert fm.mesh == "xcoarse" and fm.step_times == (None,) and fm.imaging is False and fm.runs == []

    vals = {k: v for k, v in zip(BOX_NAMES, fm.space.rows(u[None, :], {"D": tg.D, "t_zp": tg.t_zp})[0])}
    geo = mesh_mod.Geometry(vals.pop("D"), vals.pop("t_zp"))
    prot = protocol.named(tg.protocol, tg.D)
    coarse = simulate("compression", prot, Parameters(vals), mesh="xcoarse", geometry=geo)
    fine = simulate("compression", prot, Parameters(vals), mesh="coarse", geometry=geo,
                    step_times=coarse.step_time.values[1:])
    np.testing.assert_array_equal(fine.step_time.values, coarse.step_time.values)

    def resid(ds):
        ts = ds.step_time.values
        pred = {"force": np.interp(tg.time, ts, ds.force_step.values),
                "volume_zp": np.interp(tg.image_time, ts, ds.volume_zp_step.values)}
        return ob.residuals([tg], [pred])
    e = resid(coarse) - resid(fine)
    np.testing.assert_allclose(res.error, e, rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(e)) > 0.0
    # the ZP volume moves by a visible amount between the two meshes
    dv = 100.0 * abs(float(coarse.volume_zp_step[-1]) - float(fine.volume_zp_step[-1]))
    assert 0.03 < dv < 1.0, dv
    np.testing.assert_allclose(res.shift, numerical.linear_shift(J, w, e), rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(res.cov_u, np.outer(res.shift, res.shift))
    assert res.force_error_rms[tg.tag] > 0.0
    with pytest.raises(InputError, match="finer"):
        numerical.mesh_discretisation(fm, ob, u, J, w, finer="xcoarse")


def _estimates(cov_num, cov_mesh):
    """workflow.estimates on one log-scaled parameter with given parts (unit coordinates)."""
    from oomech.calibration import models, workflow
    from oomech.surrogate import curves

    box = curves.InputBox(("c0",), np.array([1.0e4]), np.array([4.0e4]), np.array([True]))
    space = models.ParameterSpace(box, ("c0",), {})
    lap = types.SimpleNamespace(sd_u=np.array([0.02]))
    prof = [types.SimpleNamespace(status="identifiable", interval_u=(-0.1, 0.1))]
    return workflow.estimates(space, np.array([0.0]), lap, np.array([[0.01 ** 2]]), prof,
                              cov_num=cov_num, cov_mesh=cov_mesh)[0]


def test_the_mesh_part_adds_in_quadrature_and_can_unbound_a_parameter():
    half = 0.5 * np.log(4.0)
    plain = _estimates(np.array([[0.03 ** 2]]), None)
    both = _estimates(np.array([[0.03 ** 2]]), np.array([[0.04 ** 2]]))
    assert plain.sd_log_mesh == 0.0
    assert both.sd_log_mesh == pytest.approx(0.04 * half)
    assert both.sd_log == pytest.approx(half * np.sqrt(0.02 ** 2 + 0.01 ** 2 + 0.03 ** 2 + 0.04 ** 2))
    assert both.sd_log_numerical == plain.sd_log_numerical and both.status == "identifiable"
    # a mesh error as wide as the box: the total interval reaches both ends
    wide = _estimates(None, np.array([[2.0 ** 2]]))
    assert wide.status == "not identifiable"


def test_mesh_error_needs_the_fom_and_a_finer_level():
    """Refused before any run: on the finest mesh, or without FOM verification."""
    from oomech.calibration import workflow
    from oomech.surrogate import modelfile
    from conftest import toy_target
    sur = modelfile.load(Path(__file__).resolve().parent.parent / "datasets" / "reference" / "surrogate.npz")
    tg = [toy_target()]
    with pytest.raises(InputError, match="mesh") as e:
        workflow.run(sur, tg, verify="fom", mesh="fine", mesh_error=True)
    assert e.value.field == "mesh"
    with pytest.raises(InputError, match="mesh_error"):
        workflow.run(sur, tg, verify="none", mesh_error=True)
