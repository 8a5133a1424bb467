import numpy as np
import pytest

from oomech.errors import InputError
from oomech.fom import mesh, spaces


@pytest.mark.parametrize("case, fraction", [("compression", 0.25), ("indentation", 0.5)])
def test_areas_and_volumes_of_curved_mesh(case, fraction):
    """Section areas and revolved volumes of ZP and OP against the exact disc/sphere values;
    the error falls at least like h^3 (isoparametric P2 boundary)."""
    geo = mesh.Geometry()
    errs = []
    for level in ("coarse", "default"):
        S = spaces.build_spaces(mesh.build(case, geo, level))
        v_zp, v_op = S.zp.w.sum(), S.op.w.sum()
        exact_op = fraction * 2 * 4 / 3 * np.pi * geo.R_in**3      # revolved volume of the section
        exact_zp = fraction * 2 * 4 / 3 * np.pi * (geo.R_out**3 - geo.R_in**3)
        errs.append(max(abs(v_zp / exact_zp - 1), abs(v_op / exact_op - 1)))
    assert errs[1] < 1e-5
    assert errs[0] / errs[1] > 6.0          # rate >= ~2.6 for h -> h/2


def test_geometry_is_an_input():
    small = mesh.build("compression", mesh.Geometry(D=120.0, t_zp=10.0), "coarse")
    r = np.hypot(*small.p)
    assert np.isclose(r.max(), 60.0) and np.any(np.isclose(r, 50.0))


def test_tags_and_levels():
    sizes = {}
    for level in mesh.LEVELS:
        cm = mesh.build("compression", level=level)
        m = cm.skfem()
        assert set(m.boundaries) == {"outer", "axis", "symmetry", "interface"}
        n, n_pole, layers = mesh.LEVELS[level]
        assert len(m.boundaries["outer"]) == n + n_pole == len(m.boundaries["interface"])
        assert len(cm.zp) == 2 * (n + n_pole) * layers and len(cm.op) == 2 * n * n_pole
        assert len(cm.zp) + len(cm.op) == m.t.shape[1]
        sizes[level] = spaces.build_spaces(cm).n_dofs
    assert sizes["coarse"] < sizes["graded"] < sizes["default"] < sizes["fine"]
    assert 3500 < sizes["default"] < 6500          # "default" is the ~5k-dof level
    assert sizes["graded"] < sizes["graded-layers"] < sizes["graded-layers-fine"]
    assert mesh.refinements("coarse") == ["default", "fine"] and mesh.finer("graded") == "graded-fine"
    assert mesh.finer(mesh.DEFAULT_LEVEL) == "graded-layers-fine"   # the default has a refinement


@pytest.mark.parametrize("case", ["compression", "indentation"])
def test_graded_arc_nodes_lie_at_their_angles(case):
    """The graded level: n equiangular arc cells from the equator to 45 degrees, n_pole from
    45 degrees to the pole, on the OP boundary and on every ZP layer; the mesh areas
    stay exact to the P2 geometry error."""
    geo = mesh.Geometry()
    n, n_pole, _ = mesh.LEVELS["graded"]
    cm = mesh.build(case, geo, "graded")
    rad = np.hypot(*cm.p)
    on_in = np.isclose(rad, geo.R_in, rtol=1e-12)
    ang = np.sort(np.degrees(np.arctan2(np.abs(cm.p[1][on_in]), cm.p[0][on_in])))
    ang = np.unique(np.round(ang, 9))
    expect = np.concatenate([np.linspace(0, 45, n + 1), np.linspace(45, 90, n_pole + 1)[1:]])
    np.testing.assert_allclose(ang, expect, atol=1e-9)
    S = spaces.build_spaces(cm)
    fraction = 0.25 if case == "compression" else 0.5
    exact_zp = fraction * 2 * 4 / 3 * np.pi * (geo.R_out**3 - geo.R_in**3)
    exact_op = fraction * 2 * 4 / 3 * np.pi * geo.R_in**3
    assert abs(S.zp.w.sum() / exact_zp - 1) < 1e-5 and abs(S.op.w.sum() / exact_op - 1) < 1e-5


def test_bad_arc_counts_name_the_field():
    with pytest.raises(InputError, match="mesh.n_pole"):
        mesh.build("compression", n=8, m=4, n_pole=0)


def test_zp_layers_are_graded_at_the_inclination_transition():
    t = mesh.thickness_grading(16)
    h = np.diff(t)
    mid = np.argmin(np.abs(0.5 * (t[1:] + t[:-1]) - 0.628))
    assert h[mid] < 0.6 * h[2] and t[0] == 0.0 and np.isclose(t[-1], 1.0)


@pytest.mark.parametrize("field, kw", [("D", {"D": -1.0}), ("t_zp", {"t_zp": 80.0}), ("D", {"D": float("nan")})])
def test_bad_geometry_names_the_field(field, kw):
    with pytest.raises(InputError, match=field):
        mesh.build("compression", mesh.Geometry(**kw))


def test_bad_case_and_level():
    with pytest.raises(InputError, match="case"):
        mesh.build("shear")
    with pytest.raises(InputError, match="mesh"):
        mesh.build("compression", level="medium")
