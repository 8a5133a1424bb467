"""The run Dataset schema (oomech.schema): what it builds, and its netCDF round trip."""
import numpy as np
import pytest
import xarray as xr
from hypothesis import given, settings, strategies as st

from oomech import io, schema
from oomech.fom import mesh, protocol
from oomech.fom.parameters import Parameters


def _run(step_time, force, params=None, geometry=None, **kw):
    prot = protocol.relaxation(142.71)
    n = step_time.size
    return schema.run_dataset("surrogate", "compression", prot, geometry or mesh.Geometry(), params or {}, step_time,
                              {"force": force, "volume_zp": np.linspace(1, 0.9, n), "volume_op": np.ones(n)}, **kw)


def test_core_variables_and_attributes():
    t = np.array([0.0, 5.0, 16.3, 316.3])
    ds = _run(t, np.array([0.0, 20.0, 80.0, 40.0]), {"c0": 2e4}, mesh.Geometry(140.0, 13.0))
    assert set(schema.CORE_VARIABLES) <= set(ds.data_vars) and set(schema.CORE_ATTRS) <= set(ds.attrs)
    assert all("units" in ds[v].attrs and "long_name" in ds[v].attrs for v in ds.variables)
    assert np.allclose(np.diff(ds.time.values), 0.1) and ds.time.values[-1] == pytest.approx(316.3)
    # linear between grid points; delta is the protocol's at both grids
    assert float(ds.force.interp(time=10.0)) == pytest.approx(20.0 + 60.0 * 5.0 / 11.3)
    np.testing.assert_allclose(ds.delta_step.values, protocol.relaxation(142.71)(t))
    assert schema.params_of(ds)["c0"] == 2e4 and schema.params_of(ds)["k_ref"] == Parameters()["k_ref"]   # the rest at Table 1
    assert schema.geometry_of(ds) == mesh.Geometry(140.0, 13.0)
    assert ds.attrs["Conventions"] == schema.CONVENTIONS and ds.attrs["param_c0_units"] == "Pa"
    with pytest.raises(ValueError, match="volume_op"):
        schema.run_dataset("fom", "compression", protocol.relaxation(142.71), mesh.Geometry(), {}, t,
                           {"force": t, "volume_zp": t})


@settings(max_examples=12, deadline=None)
@given(dts=st.lists(st.floats(0.01, 30.0), min_size=1, max_size=12), c0=st.floats(1e3, 1e5),
       D=st.floats(80.0, 200.0))
def test_netcdf_round_trip(tmp_path_factory, dts, c0, D):
    t = np.concatenate([[0.0], np.cumsum(dts)])
    F = np.sin(t) * 10.0
    ds = _run(t, F, {"c0": c0}, mesh.Geometry(D, 14.0))
    path = tmp_path_factory.mktemp("schema") / "run.nc"
    io.write_netcdf(ds, path)
    with xr.open_dataset(path) as back:
        back = back.load()
    xr.testing.assert_identical(back[list(schema.CORE_VARIABLES)], ds[list(schema.CORE_VARIABLES)])
    assert schema.params_of(back) == schema.params_of(ds)
    assert schema.geometry_of(back) == schema.geometry_of(ds)
    np.testing.assert_array_equal(back.attrs["protocol_times"], ds.attrs["protocol_times"])
