import math

import pytest
from hypothesis import given, settings, strategies as st

from oomech.errors import InputError
from oomech.fom.parameters import SPECS, Parameters, parse_assignments


def test_defaults_are_table_1():
    p = Parameters()
    table1 = dict(phi_s_ref=0.1, q=0.49558, c0=16.45e3, c1=0.60281, c2=0.26454, c3=1.0523, c_f=113.68,
                  c_fd=142.5, nu=2.1978e6, k_ref=6.6207e-13, alpha1=0.7361, alpha2=5.4603, beta=-156.0,
                  c_op=1.0, kappa_op=1e9, N=32)
    for k, v in table1.items():
        assert p[k] == v, k


def test_solver_units():
    s = Parameters().solver()
    assert s["c0"] == pytest.approx(0.01645)            # MPa
    assert s["k_ref"] == pytest.approx(6.6207e5)        # um^4 / (uN s)
    assert s["nu"] == pytest.approx(2.1978)             # MPa s
    assert s["kappa_op"] == pytest.approx(1e3) and s["c_op"] == pytest.approx(1e-6)
    assert s["N"] == 32 and isinstance(s["N"], int)


@pytest.mark.parametrize("name,value,fragment", [
    ("phi_s_ref", 0.0, "(0, 1)"), ("phi_s_ref", 1.0, "(0, 1)"), ("c3", 0.5, "(0.5, inf)"),
    ("k_ref", 0.0, "(0, inf)"), ("c0", -1.0, "(0, inf)"), ("c_f", -1.0, "[0, inf)"),
    ("nu", -1.0, "(0, inf"), ("N", 31, "even integer"), ("N", 0, "even integer"), ("N", 2.5, "integer"),
    ("kappa_op", -5.0, "(0, inf)"), ("c1", float("nan"), "finite"),
])
def test_invalid_values_name_the_field_and_range(name, value, fragment):
    with pytest.raises(InputError) as exc:
        Parameters({name: value})
    assert str(exc.value).startswith(name + ":")
    assert fragment in str(exc.value)


def test_unknown_name():
    with pytest.raises(InputError, match="bogus: unknown parameter"):
        Parameters(bogus=1.0)
    with pytest.raises(InputError, match="bogus"):
        parse_assignments(["bogus=3"])


def test_replace_derives_a_copy():
    p = Parameters()
    q = p.replace(c0=2e4)
    assert p.c0 == 16.45e3 and q.c0 == 2e4
    with pytest.raises(AttributeError):
        p.c0 = 1.0


def test_viscosity_may_be_infinite():
    assert math.isinf(Parameters(nu=math.inf).nu)


_valid = st.fixed_dictionaries({
    "phi_s_ref": st.floats(0.01, 0.99), "c3": st.floats(0.51, 5.0), "c0": st.floats(1.0, 1e6),
    "k_ref": st.floats(1e-18, 1e-9), "N": st.sampled_from([2, 4, 16, 32, 64]), "beta": st.floats(-500, 500),
})


@settings(max_examples=40, deadline=None)
@given(_valid)
def test_toml_round_trip(tmp_path_factory, values):
    p = Parameters(values)
    path = tmp_path_factory.mktemp("toml") / "p.toml"
    path.write_text(p.to_toml())
    assert Parameters.from_toml(path) == p


def test_toml_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("c3 = 0.2\n")
    with pytest.raises(InputError, match="c3"):
        Parameters.from_toml(bad)
    with pytest.raises(InputError, match="not found"):
        Parameters.from_toml(tmp_path / "missing.toml")
    assert set(SPECS) == set(Parameters())
