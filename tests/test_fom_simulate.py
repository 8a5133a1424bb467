"""The FOM through ``simulate``: schema, the paper's qualitative facts, conservation, faults.

Coarse mesh; the full-size checks live in ``oomech verify``.
"""
import numpy as np
import pytest

from oomech import api, tolerances
from oomech.errors import InputError
from oomech.fom import protocol
from oomech.fom.simulate import dissipated_work, simulate, volume_overshoot, work_per_cycle
from oomech.fom.solver import Stepping


@pytest.fixture(scope="module")
def relax():
    return simulate("compression", "relaxation", mesh="coarse")


def test_schema_units_and_attributes(relax):
    ds = relax
    for name, v in ds.variables.items():
        assert "units" in v.attrs and "long_name" in v.attrs, name
    assert ds.force.attrs["units"] == "uN" and ds.time.attrs["units"] == "s"
    assert np.allclose(np.diff(ds.time), 0.1)                        # 10 Hz
    assert float(ds.time[-1]) == pytest.approx(float(ds.step_time[-1]), abs=0.1)
    assert ds.attrs["status"] == "ok" and ds.attrs["param_c0"] == 16450.0
    assert 0 < ds.attrs["newton_iterations_per_step"] <= 8
    for name in ("force", "volume_zp", "volume_op", "force_step"):
        assert np.all(np.isfinite(ds[name]))


def test_relaxation_facts_of_the_paper(relax):
    """MODEL.md §8: fast force drop then slow decay without steady state; ZP volume falls
    on the ramp and partly recovers in the hold (xi < 0); negligible OP volume change."""
    ds = relax
    t_ramp = float(ds.attrs["protocol_times"][1])
    F = lambda t: float(np.interp(t, ds.step_time, ds.force_step))        # noqa: E731
    V = lambda t: float(np.interp(t, ds.step_time, ds.volume_zp_step))    # noqa: E731
    F_peak = F(t_ramp)
    assert F_peak == pytest.approx(float(ds.force_step.max()), rel=1e-9)
    assert 30.0 < F_peak < 200.0                                          # tens of uN
    assert F(t_ramp + 10) < 0.8 * F_peak                                  # fast drop
    assert F(t_ramp + 150) - F(t_ramp + 300) > 0.0                        # still decaying ...
    assert (F(t_ramp + 150) - F(t_ramp + 300)) < 0.05 * (F_peak - F(t_ramp + 300))  # ... slowly
    assert V(t_ramp) < 0.9                                                # ZP loses fluid on the ramp
    assert V(t_ramp + 300) > V(t_ramp) + 0.01                             # and recovers in the hold
    assert volume_overshoot(ds) < 0.0
    assert float(np.abs(ds.volume_op_step - 1).max()) < 1e-4              # OP locking-free


def test_fluid_balance(relax):
    """ZP volume change equals the fluid volume that left through the free surface."""
    ds = relax
    V0 = float(ds.volume_zp_abs_step[0])
    dV = V0 - ds.volume_zp_abs_step.values
    out = ds.outflow_zp_step.values
    assert np.max(np.abs(dV - out)) < 1e-3 * np.max(np.abs(dV))
    assert dV.max() > 0.3 * V0                  # a real exchange, not a trivial balance


def test_cyclic_dissipates_and_indentation_is_softer():
    D = 142.71
    prot = protocol.cyclic(D, rate=4.0, delta=0.4)
    cyc = simulate("compression", prot, mesh="coarse")
    assert cyc.attrs["status"] == "ok"
    assert dissipated_work(cyc) > 0.0
    assert work_per_cycle(cyc) == pytest.approx([dissipated_work(cyc)])
    ind = simulate("indentation", prot, mesh="coarse")
    assert ind.attrs["status"] == "ok"
    assert float(ind.force_step.max()) < float(cyc.force_step.max())
    assert float(1 - ind.volume_zp_step.min()) < float(1 - cyc.volume_zp_step.min())
    assert float(np.abs(ind.volume_op_step - 1).max()) < 1e-4


@pytest.mark.parametrize("kw, field", [
    (dict(times=[0, 1, 2], delta=[0, 1.0, 0.5]), "protocol.delta"),
    (dict(times=[0, 2, 1], delta=[0, 0.3, 0.5]), "protocol.time"),
    (dict(times=[0, 1], delta=[0, -0.1]), "protocol.delta"),
])
def test_bad_protocols_name_the_field(kw, field):
    with pytest.raises(InputError, match=field):
        protocol.Protocol("x", np.array(kw["times"], float), np.array(kw["delta"], float))


def test_bad_rates():
    with pytest.raises(InputError, match="rate"):
        protocol.relaxation(142.71, rate=-1.0)
    with pytest.raises(InputError, match="rate"):
        protocol.cyclic(142.71, rate=0.0)


def test_protocol_from_file(tmp_path):
    f = tmp_path / "hist.csv"
    f.write_text("# time, delta\n0, 0\n2, 0.1\n3, 0.1\n5, 0.0\n")
    p = protocol.from_file(f)
    assert p.segments() == [(0.0, 2.0, True), (2.0, 3.0, False), (3.0, 5.0, True)]
    assert p(1.0) == pytest.approx(0.05)
    bad = tmp_path / "bad.txt"
    bad.write_text("0 0 1\n1 0.1 2\n")
    with pytest.raises(InputError, match="protocol"):
        protocol.from_file(bad)


def test_failure_keeps_the_converged_part_and_never_nan():
    D = 142.71
    prot = protocol.relaxation(D, hold=5.0)
    with tolerances.override(newton_maxiter=2):
        ds = simulate("compression", prot, mesh="coarse", stepping=Stepping(max_cuts=1))
    assert ds.attrs["status"] == "failed" and "Newton" in ds.attrs["reason"]
    for name in ds.data_vars:
        assert np.all(np.isfinite(ds[name])), name
    assert ds.step_time.size >= 1 and ds.time[-1] <= ds.step_time[-1] + 1e-9


def test_one_interface_for_all_models():
    with pytest.raises(InputError, match="model"):
        api.simulate("compression", "relaxation", model="rom")
    with pytest.raises(InputError, match="model"):
        api.simulate("compression", "relaxation", model="gp")


def test_given_step_times_reproduce_the_adaptive_run(relax):
    again = simulate("compression", "relaxation", mesh="coarse", step_times=relax.step_time.values)
    np.testing.assert_array_equal(again.step_time.values, relax.step_time.values)
    np.testing.assert_allclose(again.force_step.values, relax.force_step.values, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("times", [[1.0, 0.5, 316.11428571], [1.0, 2.0], [1.0, np.nan, 316.11428571]])
def test_bad_step_times_name_the_field(times):
    with pytest.raises(InputError, match="step_times"):
        simulate("compression", "relaxation", mesh="coarse", step_times=times)
