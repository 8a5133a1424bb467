"""Volumes from the deformed surfaces (divergence theorem) equal the FOM's volume
integrals to round-off, touch only the boundary dofs, and give the analytic sphere."""
import numpy as np
import pytest

from oomech.fom import enclosed, mesh as mesh_mod, spaces
from oomech.fom.parameters import Parameters
from oomech.fom.problem import CellProblem


@pytest.mark.parametrize("case", ["compression", "indentation"])
def test_boundary_volumes_equal_the_volume_integrals(case):
    S = spaces.build_spaces(mesh_mod.build(case, None, "coarse"))
    P = CellProblem(S, Parameters({}), 1.0, None)
    E = enclosed.enclosed_volumes(S)
    rng = np.random.default_rng(3)
    X = S.node_xy
    u = np.stack([0.05 * X[0] + 1e-3 * X[0] * X[1], -0.08 * X[1] + 5e-4 * X[0] ** 2], 1)
    u += rng.normal(0.0, 0.3, u.shape)              # rough too: the identity is exact per facet
    u[S.axis_nodes, 0] = 0.0
    if case == "compression":
        u[S.symmetry_nodes, 1] = 0.0
    x = np.zeros(S.n_dofs)
    x[: S.n_u] = u.ravel()
    for a, b in zip(P.volumes(x), E.volumes(x, S.n_u)):
        assert b[0] == pytest.approx(a[0], rel=1e-12) and b[1] == pytest.approx(a[1], rel=1e-12)
    # only the boundary dofs matter
    y = x.copy()
    inner = np.setdiff1d(np.arange(S.n_u), E.u_dofs)
    y[inner] += 1.0
    assert E.volumes(y, S.n_u) == E.volumes(x, S.n_u)
    assert E.u_dofs.size < 0.3 * S.n_u


def test_reference_volumes_converge_to_the_sphere_at_fourth_order():
    # mid-nodes on the circle: the P2 arcs deviate O(h^3) in position and the volume
    # errors cancel to O(h^4); each level halves h
    g = mesh_mod.Geometry()
    exact_op = 4.0 / 3.0 * np.pi * g.R_in ** 3 / 2.0          # the compression quarter: half the cell
    errs = []
    for level in ("coarse", "default", "fine"):
        S = spaces.build_spaces(mesh_mod.build("compression", g, level))
        errs.append(abs(enclosed.enclosed_volumes(S).reference[1] - exact_op) / exact_op)
    order = np.polyfit(np.log([1.0, 0.5, 0.25]), np.log(errs), 1)[0]
    assert 3.7 < order < 4.3 and errs[0] < 1e-6


def test_column_has_no_enclosed_form():
    S = spaces.build_spaces(mesh_mod.column())
    assert enclosed.enclosed_volumes(S) is None
