"""The compiled ZP point loop, the compiled element blocks and the nested-dissection solve
agree with the references."""
import numpy as np
import pytest

from oomech.fom import blocks, fibres, solver, zona, zona_kernel
from oomech.fom.parameters import Parameters


def _states(law, paired, n=400, seed=3):
    rng = np.random.default_rng(seed)
    fam = fibres.fibre_families(law.N, paired)
    F = np.eye(3) + 0.2 * rng.standard_normal((n, 3, 3))
    F[:, :2, 2] = F[:, 2, :2] = 0.0                       # axisymmetric: no hoop shear
    F[:, 2, 2] = 1.0 + 0.15 * rng.standard_normal(n)
    th = rng.uniform(0.0, np.pi, (n, fam.n))
    M = np.stack([0.6 * np.cos(th), 0.6 * np.sin(th), np.full_like(th, 0.8)], axis=-1)
    M /= np.linalg.norm(M, axis=-1, keepdims=True)
    s_n = rng.uniform(0.6, 1.0, (n, fam.n))
    return F, M, fam, s_n


@pytest.mark.skipif(not zona_kernel.enabled(), reason="numba not installed")
@pytest.mark.parametrize("paired", [False, True])
@pytest.mark.parametrize("dt", [0.0, 0.3, 30.0])
@pytest.mark.parametrize("substeps", [1, 4])
@pytest.mark.parametrize("scheme", ["implicit", "lagged"])
@pytest.mark.parametrize("stretch", ["end", "path"])
def test_compiled_response_matches_numpy(paired, dt, substeps, scheme, stretch):
    from oomech import tolerances
    law = zona.from_params(Parameters().solver())
    F, M, fam, s_n = _states(law, paired)
    # the step's start: some fibres stretched more, some less than at its end
    F_n = F + 0.05 * np.random.default_rng(4).standard_normal(F.shape) * (np.arange(3) != 2)
    with tolerances.override(viscous_substeps=substeps, viscous_scheme=scheme, viscous_stretch=stretch):
        a = law.response(F, M, fam, s_n, dt, F_n=F_n)
        b = law.response_numpy(F, M, fam, s_n, dt, F_n=F_n)
        c = law.response(F, M, fam, s_n, dt, s_guess=a.s, F_n=F_n) if dt > 0 else None
    for name in ("S", "P", "sigma", "Cv", "A", "s"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.max(np.abs(x - y)) <= 1e-12 * np.max(np.abs(y)), name
    assert np.array_equal(a.converged, b.converged) and a.converged.all()
    # the nested scheme alone (no joint Newton), and as the fallback of a joint Newton cut
    # after two iterations: the same root
    for joint in (0, 2):
        with tolerances.override(viscous_substeps=substeps, viscous_scheme=scheme, viscous_stretch=stretch):
            e = law.response(F, M, fam, s_n, dt, F_n=F_n, joint_maxiter=joint)
        for name in ("S", "P", "sigma", "Cv", "A", "s"):
            x, y = getattr(e, name), getattr(a, name)
            assert np.max(np.abs(x - y)) <= 1e-12 * np.max(np.abs(y)), (joint, name)
        assert e.converged.all()
    # without the tangents: the same stresses and fibre variables, no tangents
    with tolerances.override(viscous_substeps=substeps, viscous_scheme=scheme, viscous_stretch=stretch):
        d = law.response(F, M, fam, s_n, dt, F_n=F_n, tangent=False)
    assert d.Cv is None and d.A is None
    for name in ("S", "P", "sigma", "s", "converged"):
        assert np.array_equal(getattr(d, name), getattr(a, name)), name
    if dt > 0:
        assert np.any(np.abs(a.s - s_n) > 1e-3)            # the viscous update did act
        # a warm start (here: the converged root itself) returns the same unique root
        assert np.max(np.abs(c.s - a.s)) <= 1e-12
        assert c.iterations < a.iterations if substeps == 1 else c.iterations <= a.iterations


def test_nested_dissection_solve_matches_natural_order():
    from oomech.fom.simulate import relaxation_problem

    P = relaxation_problem("coarse")
    st = solver.advance(P, P.initial_state(), tuple(np.arange(0.25, 2.01, 0.25)))
    ev = P.evaluate(st.x, st, 2.2)
    pat = P.scatter.reduced(P.free_mask(st))
    K = pat.matrix(ev.coo)
    b = -ev.residual[pat.free]
    if pat.order is not None:
        o = pat.order
        assert sorted(o) == list(range(pat.n))
        assert abs(K[o][:, o] - pat.permuted_matrix(ev.coo)).max() == 0.0
    x = solver.solve_reduced(pat, ev.coo, b)
    assert np.linalg.norm(K @ x - b) <= 1e-10 * np.linalg.norm(b)
    assert np.allclose(x, solver.linear_solve(K, b), rtol=0, atol=1e-10 * np.abs(x).max())


@pytest.mark.skipif(not zona_kernel.enabled(), reason="numba not installed")
def test_compiled_ooplasm_matches_numpy():
    from oomech.fom import ooplasm

    law = ooplasm.ooplasm(1.3e-3, 0.5)
    F = np.eye(3) + 0.2 * np.random.default_rng(0).standard_normal((40, 6, 3, 3))
    for x, y in zip(law.deviatoric(F), law.deviatoric_numpy(F)):
        assert x.shape == y.shape
        assert np.max(np.abs(x - y)) <= 1e-13 * np.max(np.abs(y))


@pytest.mark.skipif(not zona_kernel.enabled(), reason="numba not installed")
@pytest.mark.parametrize("field", ["zp", "op"])
@pytest.mark.parametrize("jacobian", [True, False])
def test_compiled_element_blocks_match_numpy(field, jacobian):
    """Residuals, their absolute scales and the element matrices of the mixed blocks, with
    and without the ZP's seepage terms, on random point data."""
    rng = np.random.default_rng(7)
    ne, nq = 23, 6
    g = lambda *shape: rng.standard_normal((ne, nq) + shape)         # noqa: E731
    args = (np.abs(g()), g(12, 5), np.abs(g(3)), g(5), g(5), g(), np.abs(g()), -1.0 if field == "zp" else 1.0)
    kw = {"A55": g(5, 5) if jacobian else None}
    if field == "zp":
        kw["flux"] = (g(3, 2), g(2), g(2, 5), g(2, 2), 0.37)
    else:
        kw["mass"] = -1.0 / 0.05
    ref = blocks.mixed(*args, compiled=False, **kw)
    got = blocks.mixed(*args, compiled=True, **kw)
    for x, y in zip(got, ref):
        if y is None:
            assert x is None
            continue
        assert x.shape == y.shape
        assert np.max(np.abs(x - y)) <= 1e-13 * np.max(np.abs(y))


@pytest.mark.skipif(not zona_kernel.enabled(), reason="numba not installed")
@pytest.mark.parametrize("ratio", [1.0, 3.5])
def test_compiled_point_forms_match_numpy(ratio):
    """F from the dofs, the volume map, the Darcy term with its derivatives (isotropic
    and transversely isotropic conductivity) and the five-component tangent with its
    pressure term against their numpy forms."""
    from oomech.fom import forms

    rng = np.random.default_rng(11)
    ne, nq = 17, 6
    Bu, u = 0.1 * rng.standard_normal((ne, nq, 12, 5)), rng.standard_normal((ne, 12))
    got, ref = forms.deformation_gradient(Bu, u), forms.deformation_gradient_numpy(Bu, u)
    F = ref[1]
    pairs = list(zip(got, ref))
    pairs += list(zip(forms.volume_map(F), forms.volume_map_numpy(F)))
    J = forms.volume_map_numpy(F)[0]
    k, dk, G = np.abs(rng.standard_normal((ne, nq))), rng.standard_normal((ne, nq)), rng.standard_normal((ne, nq, 2))
    N = rng.standard_normal((ne, nq, 2))
    N /= np.linalg.norm(N, axis=-1, keepdims=True)
    pairs += list(zip(forms.darcy(F, J, k, dk, G, N, ratio), forms.darcy_numpy(F, J, k, dk, G, N, ratio)))
    A, dcof = rng.standard_normal((ne, nq, 3, 3, 3, 3)), forms.volume_map_numpy(F)[2]
    pairs.append((forms.tangent55(A, -k, dcof), forms.to55(A) - k[..., None, None] * dcof))
    for x, y in pairs:
        assert x.shape == y.shape
        assert np.max(np.abs(x - y)) <= 1e-12 * np.max(np.abs(y))


def _isochoric_stretch(stretch, fam):
    """F (isochoric uniaxial stretch along e1), fibre directions M fanned from e1 to e3 and
    unrelaxed fibre variables s_n = 1, one point per value of ``stretch``."""
    F = np.zeros((stretch.size, 3, 3))
    F[:, 0, 0], F[:, 1, 1], F[:, 2, 2] = stretch, 1.0 / np.sqrt(stretch), 1.0 / np.sqrt(stretch)
    th = np.linspace(0.0, np.pi, fam.n)
    M = np.broadcast_to(np.stack([np.cos(th), np.zeros_like(th), np.sin(th)], axis=-1), (stretch.size, fam.n, 3))
    return F, M, np.ones((stretch.size, fam.n))


@pytest.mark.skipif(not zona_kernel.enabled(), reason="numba not installed")
@pytest.mark.parametrize("dt", [0.05, 3.0, 300.0])
def test_compiled_update_at_large_fibre_stretch_matches_numpy(dt):
    """Fibres stretched up to 3x (families collapsing to s = 1/lam): the compiled loop's
    joint update converges everywhere and returns the reference's root."""
    law = zona.from_params(Parameters().solver())
    fam = fibres.fibre_families(law.N, True)
    F, M, s_n = _isochoric_stretch(np.linspace(1.0, 3.0, 60), fam)
    a = law.response(F, M, fam, s_n, dt)
    b = law.response_numpy(F, M, fam, s_n, dt)
    assert a.converged.all() and b.converged.all() and np.all(np.isfinite(a.P))
    assert np.any(a.s < 0.4)                                   # families near collapse
    for name in ("P", "s"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.max(np.abs(x - y)) <= 1e-12 * np.max(np.abs(y)), name


@pytest.mark.skipif(not zona_kernel.enabled(), reason="numba not installed")
@pytest.mark.parametrize("dt", [0.05, 3.0])
def test_an_overflowing_fibre_update_stops_unconverged_before_the_iteration_limit(dt):
    """Fibres stretched 4-6x, as at an overshooting Newton trial point: exp(q g) overflows
    and the update has no root to find. Those points are reported unconverged (Newton
    rejects the trial) as soon as the overflow appears, instead of after every one of the
    nested scheme's iterations (each running the families' own to their limit: 0.5-1.3 s a
    call at such trials, against 2 ms); the points below are unaffected."""
    from oomech import tolerances

    law = zona.from_params(Parameters().solver())
    fam = fibres.fibre_families(law.N, True)
    F, M, s_n = _isochoric_stretch(np.linspace(1.0, 6.0, 11), fam)
    a = law.response(F, M, fam, s_n, dt)
    b = law.response(F[:6], M[:6], fam, s_n[:6], dt)
    assert a.converged[:6].all() and not a.converged[6:].any()
    assert a.iterations < tolerances.get().viscous_maxiter          # 101 before the early stop
    np.testing.assert_array_equal(a.P[:6], b.P)


@pytest.mark.skipif(not zona_kernel.enabled(), reason="numba not installed")
def test_a_degenerate_point_gives_non_finite_stress_not_an_exception():
    """A collapsed element (F = 0, det C = 0) divides by zero inside the compiled loop: the
    point's stress is non-finite, which Newton rejects as a failed trial, and the other
    points are unaffected."""
    law = zona.from_params(Parameters().solver())
    fam = fibres.fibre_families(law.N, True)
    F = np.stack([np.zeros((3, 3)), np.diag([1.1, 0.95, 0.96])])
    M = np.broadcast_to(np.array([0.6, 0.0, 0.8]), (2, fam.n, 3))
    s_n = np.full((2, fam.n), 0.9)
    a = law.response(F, M, fam, s_n, 0.3)
    b = law.response_numpy(F[1:], M[1:], fam, s_n[1:], 0.3)
    assert not np.isfinite(a.P[0]).all()
    np.testing.assert_allclose(a.P[1:], b.P, rtol=1e-12, atol=0)
