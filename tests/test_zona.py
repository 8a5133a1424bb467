"""The ZP law at material points: each test fails if the law is wrong."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from conftest import complex_step, fd_tangent, random_states, rel
from oomech.fom import fibres, tensors as T


def test_stress_is_energy_derivative(law):
    F, M, fam, s = random_states(40, seed=1, s_low=0.8)
    assert np.all(np.linalg.det(F) > law.phi)
    P = law.stress(F, M, fam.weights, s).P
    assert rel(P, complex_step(lambda G: law.energy(G, M, fam.weights, s), F)) < 1e-8


def test_material_tangent_vs_finite_differences(law):
    F, M, fam, s = random_states(20, seed=2, s_low=0.85)
    S, Cv = law.material_tangent(F, M, fam.weights, s)
    A = T.first_piola_tangent(F, S, Cv)
    Afd = fd_tangent(lambda G: law.stress(G, M, fam.weights, s).P, F)
    assert rel(A, Afd) < 1e-6


@pytest.mark.parametrize("dt", [0.01, 1.0, 100.0])
@pytest.mark.parametrize("scheme", ["implicit", "lagged"])
def test_algorithmic_tangent_of_viscous_update(law, dt, scheme):
    from oomech import tolerances
    F, M, fam, s = random_states(12, seed=3, s_low=0.97)
    with tolerances.override(viscous_scheme=scheme):
        R = law.response(F, M, fam.weights, s, dt)
        assert R.converged.all()
        assert np.any(np.abs(R.s - s) > 1e-6)        # the update did something
        Afd = fd_tangent(lambda G: law.response(G, M, fam.weights, s, dt).P, F)
    assert rel(R.A, Afd) < 1e-6


def test_reference_state_is_stress_free(law):
    fam = fibres.fibre_families(32)
    M = fibres.fibre_directions(np.linspace(0, np.pi / 2, 7), np.broadcast_to(np.eye(3), (7, 3, 3)), fam)
    F = np.broadcast_to(np.eye(3), (7, 3, 3)).copy()
    st = law.stress(F, M, fam.weights, np.ones((7, 32)))
    assert np.abs(st.sigma).max() < 1e-15
    assert np.all(np.isfinite(law.material_tangent(F, M, fam.weights, np.ones((7, 32)))[1]))


def test_symmetry_and_objectivity(law):
    F, M, fam, s = random_states(20, seed=4, s_low=0.9)
    sig = law.stress(F, M, fam.weights, s).sigma
    assert np.abs(sig - np.swapaxes(sig, -1, -2)).max() < 1e-14 * np.abs(sig).max()
    Q = np.linalg.qr(np.random.default_rng(5).standard_normal((20, 3, 3)))[0]
    sigQ = law.stress(Q @ F, M, fam.weights, s).sigma
    assert np.abs(sigQ - Q @ sig @ np.swapaxes(Q, -1, -2)).max() < 1e-12 * np.abs(sig).max()


def test_fibres_in_compression_carry_nothing(law, params):
    import dataclasses
    fam = fibres.fibre_families(32)
    rng = np.random.default_rng(6)
    n = 10
    frame = np.linalg.qr(rng.standard_normal((n, 3, 3)))[0]
    M = fibres.fibre_directions(rng.uniform(0, np.pi / 2, n), frame, fam)
    # pure contraction: every fibre direction shortens
    F = np.einsum("n,ij->nij", rng.uniform(0.7, 0.95, n), np.eye(3)) @ frame
    s = rng.uniform(0.9, 1.0, (n, 32))
    lam = law.kinematics(F, M).lam
    assert np.all(lam < 1)
    matrix_only = dataclasses.replace(law, c_f=0.0, c_fd=0.0)
    np.testing.assert_allclose(law.stress(F, M, fam.weights, s).sigma,
                               matrix_only.stress(F, M, fam.weights, s).sigma, rtol=0, atol=1e-16)
    # the matrix alone does respond (the test can fail)
    assert np.abs(matrix_only.stress(F, M, fam.weights, s).sigma).max() > 1e-4


def test_macaulay_edges_stay_finite(law):
    fam = fibres.fibre_families(32)
    M = fibres.fibre_directions(np.array([0.0]), np.eye(3)[None], fam)    # all fibres along e3
    for lam3 in (1.0, 1.0 + 1e-14, 1.0 - 1e-14):
        F = np.diag([1.0, 1.0, lam3])[None]
        for s in (np.ones((1, 32)), np.full((1, 32), 1.0 / lam3)):
            R = law.response(F, M, fam.weights, s, 0.1)
            assert np.all(np.isfinite(R.A)) and np.all(np.isfinite(R.P))


def test_axisymmetric_shear_cancels_and_paired_set_is_exact(law):
    rng = np.random.default_rng(7)
    n = 25
    R, Z = rng.uniform(1, 60, n), rng.uniform(-60, 60, n)
    frame = fibres.spherical_frame_axisym(R, Z)
    theta = fibres.inclination(rng.uniform(0, 1, n))
    F = np.zeros((n, 3, 3))
    F[:, :2, :2] = np.eye(2) + 0.2 * rng.standard_normal((n, 2, 2))
    F[:, 2, 2] = rng.uniform(0.8, 1.3, n)
    full, half = fibres.fibre_families(32), fibres.fibre_families(32, paired=True)
    Mf, Mh = fibres.fibre_directions(theta, frame, full), fibres.fibre_directions(theta, frame, half)
    sig = law.stress(F, Mf, full.weights, np.ones((n, 32))).sigma
    assert np.abs(sig[:, :2, 2]).max() < 1e-14 * np.abs(sig).max()
    sn_f, sn_h = np.full((n, 32), 0.99), np.full((n, 16), 0.99)
    Rf = law.response(F, Mf, full, sn_f, 0.5)
    Rh = law.response(F, Mh, half, sn_h, 0.5)
    np.testing.assert_allclose(Rh.P, Rf.P, rtol=0, atol=1e-13 * np.abs(Rf.P).max())
    # the axisymmetric formulation uses F_rr, F_rz, F_zr, F_zz, F_tt only
    ax = [(0, 0), (0, 1), (1, 0), (1, 1), (2, 2)]
    Af = np.array([[Rf.A[:, i, J, k, L] for (k, L) in ax] for (i, J) in ax])
    Ah = np.array([[Rh.A[:, i, J, k, L] for (k, L) in ax] for (i, J) in ax])
    np.testing.assert_allclose(Ah, Af, rtol=0, atol=1e-11 * np.abs(Af).max())


def _held_stretch_point(law):
    fam = fibres.fibre_families(32, paired=False)
    M = fibres.fibre_directions(np.array([np.deg2rad(60.0)]), np.eye(3)[None], fam)
    F = np.diag([1.1, 1.1, 0.85])[None]
    return F, M, fam


def _exact_rate(law, F, M, w):
    kin = law.kinematics(F, M)

    def rhs(t, s):
        s = s[None]
        g = law._g(kin, w, s)
        K, *_, E = law._viscous_terms(kin, w, s, s, g)      # X at the current s: the true rate
        return (-K * E[..., None] * s)[0]
    return rhs


def test_viscous_update_converges_to_ode_at_first_order(law):
    F, M, fam = _held_stretch_point(law)
    T_end = 50.0
    ref = solve_ivp(_exact_rate(law, F, M, fam.weights), (0, T_end), np.ones(32), method="Radau",
                    rtol=1e-12, atol=1e-14).y[:, -1]
    assert ref.min() < 0.995             # a real relaxation over the interval
    errs, steps = [], [25, 50, 100, 200, 400]
    for n in steps:
        s = np.ones((1, 32))
        for _ in range(n):
            upd = law.update(F, M, fam.weights, s, T_end / n)
            assert upd.converged.all()
            s = upd.s
        errs.append(np.abs(s[0] - ref).max())
    order = -np.polyfit(np.log(steps), np.log(errs), 1)[0]
    assert errs[-1] < 1e-3
    assert 0.85 < order < 1.15, (order, errs)


def test_update_is_bounded_and_never_nan(law):
    F, M, fam, s = random_states(300, seed=8, s_low=0.85)
    for dt in (1e-4, 1.0, 1e4):
        U = law.update(F, M, fam.weights, s, dt)
        lam = law.kinematics(F, M).lam
        assert np.all(np.isfinite(U.s)) and np.all(np.isfinite(U.ds_dC))
        assert np.all(U.s <= s + 1e-15)
        assert np.all(U.s >= np.minimum(s, 1 / lam) - 1e-15)


def test_inputs_not_modified(law):
    F, M, fam, s = random_states(5, seed=9)
    F0, M0, s0 = F.copy(), M.copy(), s.copy()
    law.response(F, M, fam.weights, s, 1.0)
    assert np.array_equal(F, F0) and np.array_equal(M, M0) and np.array_equal(s, s0)


@pytest.mark.parametrize("scheme", ["implicit", "lagged"])
def test_update_converges_in_long_holds_after_large_stretch(law, scheme):
    """Families collapsing onto lambda_fd -> 1 (the factor X reaches e^100 and more) used
    to make the coupled Newton cycle; the nested monotone scheme must converge at every
    point and step, and satisfy the backward-Euler equation it claims to solve: with X at
    the start of the step (lagged), s (1 + dt Gamma(s; X(s_n))) = s_n; with X at its end
    (implicit), backward Euler in w = 1/X, w(s) = w(s_n) - dt |beta| e^{qg} T(s) with
    T = phi c0 c_fd lam <s lam - 1>^(p-1) / (N nu) (MODEL.md §3 written in w)."""
    from oomech import tolerances
    F1, M, fam, _ = random_states(150, seed=3, spread=0.25)
    s = np.ones((150, fam.n))
    steps = [(k / 10, 1.6) for k in range(1, 11)] + [(1.0, 0.2)] * 30 + [(1.0, 30.0)] * 10
    p = 2.0 * law.c3
    pref = law.phi * law.c0 / (law.N * law.nu)
    for a, dt in steps:
        F = np.eye(3) + a * (F1 - np.eye(3))
        with tolerances.override(viscous_scheme=scheme, viscous_substeps=1):
            r = law.response(F, M, fam, s, dt)
        assert r.converged.all() and np.isfinite(r.s).all() and np.isfinite(r.A).all()
        # each family's residual changes sign within a relative 1e-10 of s (r is
        # increasing in s_i at frozen g), and g is consistent with s
        kin = law.kinematics(F, M, fam)
        g = law._g(kin, fam.weights, r.s)
        E = np.exp(law.q * g)[:, None]
        lam = kin.lam

        def resid(x):
            T = pref * law.c_fd * lam * np.maximum(x * lam - 1.0, 0.0) ** (p - 1.0)
            if scheme == "lagged":
                X = np.exp(-law.beta * (1.0 / s - 1.0))
                return x * (1.0 + dt * X * x * T * E) - s
            w, w_n = np.exp(law.beta * (1.0 / x - 1.0)), np.exp(law.beta * (1.0 / s - 1.0))
            return (w - w_n + dt * abs(law.beta) * E * T) / w_n      # increasing in x

        assert np.all(resid(r.s * (1 + 1e-10)) >= 0.0) and np.all(resid(r.s * (1 - 1e-10)) <= 0.0)
        s = r.s
    assert s.min() < 0.6          # the hold did drive families far into relaxation


@pytest.mark.parametrize("scheme", ["implicit", "lagged"])
def test_substeps_are_repeated_single_updates(law, scheme):
    """m sub-steps of one response over dt are m single updates over dt/m, each started
    from the one before (and with the stretch-ratio factor at its own start or end), and
    the tangent chains through them."""
    from oomech import tolerances
    F, M, fam, s = random_states(12, seed=3, s_low=0.97)
    dt, m = 1.0, 5
    seq = s
    with tolerances.override(viscous_scheme=scheme):
        for _ in range(m):
            seq = law.update(F, M, fam.weights, seq, dt / m).s
    with tolerances.override(viscous_substeps=m, viscous_scheme=scheme):
        R = law.response(F, M, fam.weights, s, dt)
        assert R.converged.all()
        assert np.max(np.abs(R.s - seq)) <= 1e-13
        # differs from one step over dt: the lagged factor matters at these states
        assert np.max(np.abs(R.s - law.update(F, M, fam.weights, s, dt).s)) > 1e-2
        Afd = fd_tangent(lambda G: law.response(G, M, fam.weights, s, dt).P, F)
        assert rel(R.A, Afd) < 1e-6


def test_substeps_converge_to_ode_at_first_order(law):
    """One step over a long hold: the sub-stepped update approaches the ODE's solution at
    the rate of backward Euler in the sub-step (fitted), where one sub-step is far off."""
    from oomech import tolerances
    F, M, fam = _held_stretch_point(law)
    T_end = 50.0
    ref = solve_ivp(_exact_rate(law, F, M, fam.weights), (0, T_end), np.ones(32), method="Radau",
                    rtol=1e-12, atol=1e-14).y[:, -1]
    errs, counts = [], [25, 50, 100, 200]
    for m in counts:
        with tolerances.override(viscous_substeps=m):
            r = law.response(F, M, fam.weights, np.ones((1, 32)), T_end)
        assert r.converged.all()
        errs.append(np.abs(r.s[0] - ref).max())
    order = -np.polyfit(np.log(counts), np.log(errs), 1)[0]
    one = np.abs(law.response(F, M, fam.weights, np.ones((1, 32)), T_end).s[0] - ref).max()
    assert errs[-1] < 1e-3 < one
    assert 0.85 < order < 1.15, (order, errs)


@pytest.mark.parametrize("scheme", ["implicit", "lagged"])
def test_path_substeps_tangent_vs_finite_differences(law, scheme):
    """Sub-steps along the stretch path (step start F_n held fixed): the algorithmic
    tangent, with each sub-step's share of d lam^2/dC, is dP/dF; and the path changes the
    answer against end-of-step sub-steps."""
    from oomech import tolerances
    F, M, fam, s = random_states(12, seed=3, s_low=0.97)
    F_n = 0.5 * (F + np.eye(3))
    with tolerances.override(viscous_substeps=4, viscous_scheme=scheme, viscous_stretch="path"):
        R = law.response(F, M, fam.weights, s, 1.0, F_n=F_n)
        assert R.converged.all()
        assert np.max(np.abs(R.s - law.response(F, M, fam.weights, s, 1.0).s)) > 1e-3   # no F_n: the end's stretch
        Afd = fd_tangent(lambda G: law.response(G, M, fam.weights, s, 1.0, F_n=F_n).P, F)
    assert rel(R.A, Afd) < 1e-6


def _path_rate(law, F, F_n, M, w, T_end):
    """The fibre ODE along a step whose squared fibre stretches grow linearly in time from
    those of F_n to those of F, the matrix part of g held at F (what path sub-steps
    integrate)."""
    kin = law.kinematics(F, M)
    lam2_n = law.kinematics(F_n, M).lam ** 2

    def rhs(t, s):
        k = kin.on_path(lam2_n, min(t / T_end, 1.0 - 1e-15))
        s = s[None]
        K, *_, E = law._viscous_terms(k, w, s, s, law._g(k, w, s))
        return (-K * E[..., None] * s)[0]
    return rhs


def test_path_substeps_follow_the_loading_at_first_order(law):
    """One step of a slow ramp from rest to a large stretch: sub-steps along the path
    converge to the ODE along the ramp at first order in the sub-step; sub-steps at the
    end-of-step stretch converge to another curve (the stretch held from the start), so
    their error against the ramp stalls."""
    from oomech import tolerances
    F, M, fam = _held_stretch_point(law)
    F_n = np.eye(3)[None]
    T_end = 50.0
    ref = solve_ivp(_path_rate(law, F, F_n, M, fam.weights, T_end), (0, T_end), np.ones(32), method="Radau",
                    rtol=1e-12, atol=1e-14).y[:, -1]
    assert ref.min() < 0.997            # the fibres relax during the ramp
    errs, end_errs, counts = [], [], [16, 32, 64, 128]
    for m in counts:
        for stretch, out in (("path", errs), ("end", end_errs)):
            with tolerances.override(viscous_substeps=m, viscous_scheme="implicit", viscous_stretch=stretch):
                r = law.response(F, M, fam.weights, np.ones((1, 32)), T_end, F_n=F_n)
            assert r.converged.all()
            out.append(np.abs(r.s[0] - ref).max())
    order = -np.polyfit(np.log(counts), np.log(errs), 1)[0]
    assert 0.85 < order < 1.15, (order, errs)
    assert errs[-1] < 0.1 * end_errs[-1], (errs, end_errs)
    assert end_errs[-1] > 0.5 * end_errs[0], end_errs           # no convergence to the ramp


def test_implicit_x_is_closer_to_the_ode_than_the_lagged_factor(law):
    """The default fibre update (X at the end of each sub-step, backward Euler in w = 1/X)
    against the lagged one (X at its start), same sub-steps, one step of a 5 s hold at a
    large stretch: both first order, the implicit one several times closer to the ODE
    (measured 5.5-6x at 1, 4 and 16 sub-steps)."""
    from oomech import tolerances
    F, M, fam = _held_stretch_point(law)
    T_end = 5.0
    ref = solve_ivp(_exact_rate(law, F, M, fam.weights), (0, T_end), np.ones(32), method="Radau",
                    rtol=1e-12, atol=1e-14).y[:, -1]
    assert 1.0 - ref.min() > 5e-4                            # the hold does relax the fibres
    for m in (1, 4, 16):
        err = {}
        for scheme in ("implicit", "lagged"):
            with tolerances.override(viscous_substeps=m, viscous_scheme=scheme):
                err[scheme] = np.abs(law.response(F, M, fam.weights, np.ones((1, 32)), T_end).s[0] - ref).max()
        assert err["implicit"] * 4.0 < err["lagged"], (m, err)


def test_fibre_relaxation_accelerates_itself_at_negative_beta():
    """Eq. 12's rate grows like exp(-beta (1/s - 1)) as s falls: at beta = -156 (Table 1)
    a family held at a fixed stretch relaxes in a burst, its rate rising many times above
    the initial one before the family collapses onto lambda_fd = 1 (the sharp points of
    the ZP volume curves, benchmarks/zp_kinks.py); at beta = 0 the rate only decays."""
    from oomech.fom import zona
    from oomech.fom.parameters import Parameters

    t = np.linspace(0.0, 400.0, 2001)
    peaks = {}
    for beta in (-156.0, 0.0):
        law = zona.from_params(Parameters(beta=beta).solver())
        F, M, fam = _held_stretch_point(law)
        rhs = _exact_rate(law, F, M, fam.weights)
        sol = solve_ivp(rhs, (0.0, t[-1]), np.ones(fam.n), method="Radau", rtol=1e-10, atol=1e-13,
                        dense_output=True)
        S = sol.sol(t)
        rate = -np.array([rhs(tt, S[:, k]) for k, tt in enumerate(t)])      # (times, families)
        i = int(np.argmax(rate.max(axis=0)))                                 # the fastest family
        assert S[i, -1] < 0.98                                               # it did relax
        peaks[beta] = (rate[:, i].max() / rate[0, i], t[int(np.argmax(rate[:, i]))])
    assert peaks[-156.0][0] > 10.0 and peaks[-156.0][1] > 10.0, peaks
    assert peaks[0.0][0] == pytest.approx(1.0, abs=1e-9) and peaks[0.0][1] == 0.0, peaks
