"""Intrusive POD-Galerkin ROM: supremizers, derivative check, reproduction of a training
parameter, error falling with the modes, ECSW, the model file and the common interface."""
import copy

import numpy as np
import pytest

from oomech import tolerances
from oomech.fom import protocol as protocol_mod
from oomech.fom.parameters import Parameters
from oomech.fom.simulate import simulate
from oomech.fom.solver_table import FAST
from oomech.rom import galerkin, modelfile
from oomech.rom.regression import Snapshots
from oomech.surrogate.curves import InputBox

PROT = protocol_mod.Protocol("short", np.array([0.0, 3.0, 8.0]), np.array([0.0, 0.3, 0.3]))
C0 = (1.2e4, 2.4e4)           # training values (Pa); the held-out one lies between
#: the snapshots' FOM solver (the ROM integrates with its snapshots' table): the fast one,
#: as these checks compare the ROM with the FOM's own discrete solution, not the converged one
SOLVER = FAST


def _x(ds):
    n = ds.sizes["step_time"]
    return np.concatenate([np.stack([ds.u_r.values, ds.u_z.values], -1).reshape(n, -1), ds.mu.values, ds.p.values], 1)


@pytest.fixture(scope="module", autouse=True)
def tight_newton():
    """These checks compare the ROM with the FOM's discrete solution to 1e-4 of peak
    force and below: both are solved to 1e-9 of the force scale, not the default 1e-6."""
    with tolerances.override(newton_rtol=1e-9):
        yield


@pytest.fixture(scope="module")
def fom_runs():
    return {c0: simulate("compression", PROT, Parameters({"c0": c0}), mesh="coarse", fields=True, solver=SOLVER)
            for c0 in C0 + (1.7e4,)}


def _snapshots(runs, solver=None, case="compression"):
    X = [_x(runs[c]) for c in C0]
    ns = min(x.shape[0] for x in X)
    ds = runs[C0[0]]
    n_u, n_mu, n_p = 2 * ds.sizes["node"], ds.sizes["zp_vertex"], ds.sizes["op_vertex"]
    box = InputBox(("c0",), np.array([1.0e4]), np.array([3.0e4]), np.array([True]))
    return Snapshots(f"{case}_short", np.array([[c] for c in C0]), np.array(["train"] * 2),
                     np.stack([x[:ns] for x in X]), {}, np.arange(ns), n_u, n_mu, n_p, box,
                     np.zeros(ns), np.array([0, ns - 1]), {"case": case, "label": "short", "kind": "file",
                                                           "options": [], "mesh": "coarse",
                                                           "solver": SOLVER if solver is None else solver},
                     "test")


@pytest.fixture(scope="module")
def snap(fom_runs):
    return _snapshots(fom_runs)


@pytest.fixture(scope="module")
def rom(snap):
    return galerkin.reduce(snap, energy=1.0 - 1e-12, max_modes=(80, 40, 10))


def _force_error(ds, ref):
    t = ref.step_time.values
    f = np.interp(t, ds.step_time.values, ds.force_step.values)
    return float(np.max(np.abs(f - ref.force_step.values)) / np.max(np.abs(ref.force_step.values)))


def test_reductor_leaves_snapshots_alone_and_supremizers_restore_inf_sup(snap):
    before = copy.deepcopy(snap.fields)
    r = galerkin.reduce(snap, energy=1.0 - 1e-8, max_modes=(20, 10, 4))
    assert np.array_equal(snap.fields, before)
    b = r.meta["inf_sup"]
    assert r.n_supremizers >= 1
    # with supremizers the reduced inf-sup constant equals the FOM's on the pressure space
    assert b["with_supremizers"] == pytest.approx(b["fom_on_pressure_space"], rel=1e-6)
    assert b["without_supremizers"] <= b["with_supremizers"] * (1 + 1e-9)
    cols = np.ptp(r.V, axis=0) > 0
    assert cols.all()
    assert np.allclose(r.V.T @ r.V, np.eye(r.k), atol=1e-8)   # orthonormal columns


def test_reduced_jacobian_is_the_derivative_of_the_reduced_residual(rom):
    from oomech.fom import mesh as mesh_mod
    from oomech.fom.simulate import obstacles

    rec = []
    traj, R, _ = galerkin.integrate(rom, {"c0": 1.7e4}, None, PROT, record=rec)
    assert traj.status == "ok"
    st, x, t = rec[len(rec) // 2]
    geo = mesh_mod.Geometry()
    place = obstacles("compression", geo)
    R.set_obstacles(lambda tt: place(float(PROT(tt))))
    a = np.linalg.lstsq(rom.V, x, rcond=None)[0]
    free = R.full.free_mask(st)
    Vf = rom.V.copy()
    Vf[~free] = 0.0

    def rr(a):
        return Vf.T @ R.evp.evaluate(rom.V @ a, st, t, jacobian=False).residual

    ev = R.evp.evaluate(rom.V @ a, st, t)
    K = R.reduced_jacobian(ev.coo, Vf, rom.V)
    v = np.random.default_rng(0).standard_normal(rom.k)
    errs = []
    for h in (1e-4, 1e-5):
        fd = (rr(a + h * v) - rr(a - h * v)) / (2 * h)
        errs.append(np.linalg.norm(fd - K @ v) / np.linalg.norm(fd))
    assert errs[1] < 1e-6 and errs[1] < errs[0]           # O(h^2): exact derivative


def _reproduces_training_and_converges(rom, fom_runs, prot, modes=(2, 6, 20)):
    # on the FOM's own steps, a training parameter comes back to the projection error
    ref0 = fom_runs[C0[0]]
    ds = galerkin.simulate(rom, protocol=prot, params={"c0": C0[0]}, step_times=ref0.step_time.values)
    assert ds.attrs["status"] == "ok" and ds.attrs["model"] == "rom"
    assert np.array_equal(ds.step_time.values, ref0.step_time.values)
    assert _force_error(ds, ref0) < 1e-4
    assert np.max(np.abs(ds.volume_zp_step.values - ref0.volume_zp_step.values)) < 1e-5
    # held-out parameter: error decreases as modes are added
    ref = fom_runs[1.7e4]
    errs = []
    for k in modes:     # a wall budget: a poor basis may crawl through contact onset
        ds = galerkin.simulate(rom.truncated(k, k, 2), protocol=prot, params={"c0": 1.7e4}, max_wall=120.0)
        assert ds.attrs["status"] == "ok", (k, ds.attrs["reason"])
        errs.append(_force_error(ds, ref))
    assert errs[-1] < errs[0]
    assert errs[-1] < 0.02
    return errs


def test_training_parameter_reproduced_and_error_falls_with_modes(rom, fom_runs):
    _reproduces_training_and_converges(rom, fom_runs, PROT)


def test_long_reduced_newton_steps_are_shortened_without_changing_the_solution(rom, fom_runs):
    """A reduced Newton step moving some dof more than ``reduced_newton_max_du`` D is
    shortened before the line search. The default bound (0.05 D) does not bind on ordinary
    steps (the run is bit-identical without it); a tight bound (0.001 D) binds (more
    iterations per step) and the converged curve is the same."""
    from oomech import tolerances

    ref = fom_runs[1.7e4]

    def run(cap):
        with tolerances.override(reduced_newton_max_du=cap):
            return galerkin.simulate(rom, protocol=PROT, params={"c0": 1.7e4}, step_times=ref.step_time.values)
    default, free, tight = galerkin.simulate(rom, protocol=PROT, params={"c0": 1.7e4},
                                             step_times=ref.step_time.values), run(1e9), run(1e-3)
    assert all(d.attrs["status"] == "ok" for d in (default, free, tight))
    assert np.array_equal(default.force_step.values, free.force_step.values)
    assert tight.attrs["newton_iterations_per_step"] > default.attrs["newton_iterations_per_step"] + 0.5
    F = default.force_step.values
    np.testing.assert_allclose(tight.force_step.values, F, rtol=0, atol=1e-6 * np.max(np.abs(F)))


def test_the_rom_of_the_indentation_case_does_the_same():
    """The same reductor on the indentation case (a rigid sphere on the ZP: contact on a
    small cap), measured: training parameter to 9e-6 in force, held-out force error 20 %,
    0.50 %, 0.47 % with 2, 6, 20 u and mu modes."""
    prot = protocol_mod.Protocol("short", np.array([0.0, 3.0, 8.0]), np.array([0.0, 0.2, 0.2]))
    runs = {c0: simulate("indentation", prot, Parameters({"c0": c0}), mesh="coarse", fields=True, solver=SOLVER)
            for c0 in C0 + (1.7e4,)}
    rom = galerkin.reduce(_snapshots(runs, case="indentation"), energy=1.0 - 1e-12, max_modes=(80, 40, 10))
    assert rom.case == "indentation"
    errs = _reproduces_training_and_converges(rom, runs, prot)
    assert errs[1] < 0.5 * errs[0]


def test_the_rom_follows_an_unloading_cycle():
    """Load and unload (the cyclic protocol's shape, shortened): the platen withdraws, the
    contact force falls back towards zero. The same reduction reproduces a training
    parameter (measured: 6e-7 in force) and converges with the modes on the way back
    (held-out force error 202 % with 2 u and mu modes, 0.49 % with 20; the 6-mode basis
    crawls through contact onset at t = 0.7 s, as on the relaxation in
    benchmarks/rom_galerkin.json, so it is left out)."""
    prot = protocol_mod.Protocol("cycle", np.array([0.0, 3.0, 6.0]), np.array([0.0, 0.3, 0.0]))
    runs = {c0: simulate("compression", prot, Parameters({"c0": c0}), mesh="coarse", fields=True, solver=SOLVER)
            for c0 in C0 + (1.7e4,)}
    ref = runs[1.7e4].force_step.values
    assert ref[-1] < 0.2 * ref.max()                       # the unloading really unloads
    rom = galerkin.reduce(_snapshots(runs), energy=1.0 - 1e-12, max_modes=(80, 40, 10))
    _reproduces_training_and_converges(rom, runs, prot, modes=(2, 20))


def test_sparse_nnls_finds_sparse_weights():
    rng = np.random.default_rng(1)
    G = np.abs(rng.standard_normal((60, 40)))
    true = np.zeros(40)
    true[[3, 17, 29]] = [0.5, 2.0, 1.0]
    xi, res = galerkin.sparse_nnls(G, G @ true, 1e-10)
    assert res < 1e-8 and np.all(xi >= 0)
    assert set(np.nonzero(xi > 1e-9)[0]) == {3, 17, 29}


def test_sampled_spaces_with_unit_weights_reproduce_the_residual():
    from oomech.fom import problem, solver
    from oomech.fom.simulate import relaxation_problem

    P = relaxation_problem("coarse")
    st = solver.advance(P, P.initial_state(), (0.25, 0.5, 0.75, 1.0))
    S = P.spaces
    S2 = S.sampled(np.arange(S.zp.shape[0]), np.ones(S.zp.shape[0]), np.arange(S.op.shape[0]), np.ones(S.op.shape[0]))
    P2 = problem.CellProblem(S2, P.params, P.penalty, P.obstacles_at)
    a, b = P.evaluate(st.x, st, 1.2), P2.evaluate(st.x, st, 1.2)
    assert np.array_equal(a.residual, b.residual)
    half = np.arange(0, S.zp.shape[0], 2)
    S3 = S.sampled(half, np.full(half.size, 2.0), np.arange(S.op.shape[0]), np.ones(S.op.shape[0]))
    assert np.array_equal(S3.zp.w, 2.0 * S.zp.w[half]) and np.array_equal(S3.zp.udofs, S.zp.udofs[half])


def test_pointwise_spaces_are_the_same_discrete_problem():
    # every quadrature point as a one-point element, internal variables re-laid: the
    # residual and the assembled Jacobian are the FOM's to round-off, the point sample of
    # every point with unit weights likewise, and a point's weight scales its contribution
    from oomech.fom import problem, solver
    from oomech.fom.simulate import relaxation_problem

    P = relaxation_problem("coarse")
    st = solver.advance(P, P.initial_state(), (0.25, 0.5, 0.75, 1.0))
    S = P.spaces
    Pw = problem.CellProblem(S.pointwise(), P.params, P.penalty, P.obstacles_at)
    a, b = P.evaluate(st.x, st, 1.2), Pw.evaluate(st.x, st.pointwise(), 1.2)
    assert np.abs(a.residual).max() > 0
    assert np.allclose(b.residual, a.residual, rtol=0, atol=1e-11 * np.abs(a.residual).max())
    every = np.ones(S.n_dofs, dtype=bool)
    Ka, Kb = P.scatter.reduced(every).matrix(a.coo), Pw.scatter.reduced(every).matrix(b.coo)
    assert abs(Ka - Kb).max() <= 1e-11 * abs(Ka).max()
    assert np.allclose(b.s.reshape(a.s.shape), a.s, rtol=1e-12, atol=0)
    nz, no = S.zp.R.size, S.op.R.size
    same = S.sampled(np.arange(nz), np.ones(nz), np.arange(no), np.ones(no), unit="point")
    assert np.array_equal(same.zp.w, S.pointwise().zp.w)
    nq = S.zp.shape[1]
    pick = S.sampled(np.array([7, 7 + nq]), np.array([3.0, 0.5]), np.array([0]), np.array([1.0]), unit="point")
    e, q = divmod(7, nq)
    assert pick.zp.shape == (2, 1)
    assert np.allclose(pick.zp.w[:, 0], [3.0 * S.zp.w[e, q], 0.5 * S.zp.w[e + 1, q]], rtol=1e-15)
    assert np.array_equal(pick.zp.udofs, S.zp.udofs[[e, e + 1]]) and np.array_equal(pick.zp.Bu[1, 0], S.zp.Bu[e + 1, q])
    with pytest.raises(ValueError):
        S.sampled(np.array([nz]), np.ones(1), np.array([0]), np.ones(1), unit="point")


@pytest.mark.parametrize("unit", ["element", "point"])
def test_ecsw_samples_fewer_elements_and_stays_close(rom, fom_runs, tmp_path, unit):
    small = rom.truncated(6, 6, 2)
    h = galerkin.train_ecsw(small, [{"c0": C0[0]}, {"c0": C0[1]}], tol=2e-2, protocol=PROT, unit=unit)
    e = h.meta["ecsw"]
    assert h.sampling == unit and e["unit"] == unit
    assert e["zp_sampled"] + e["op_sampled"] < e["of"]
    assert np.all(h.zp_weights > 0) and np.all(h.op_weights > 0)
    plain = galerkin.simulate(small, protocol=PROT, params={"c0": 1.7e4})
    hyper = galerkin.simulate(h, protocol=PROT, params={"c0": 1.7e4})
    assert hyper.attrs["status"] == "ok"
    assert _force_error(hyper, plain) < 0.05
    # file round trip: same model, same answer; loading executes nothing
    path = modelfile.save_galerkin(h, tmp_path / "g.npz")
    assert modelfile.kind(path) == "galerkin"
    g = modelfile.load_galerkin(path)
    assert np.array_equal(g.V, h.V) and np.array_equal(g.zp_rows, h.zp_rows) and g.sampling == unit
    from oomech.api import simulate as api_simulate
    again = api_simulate("compression", PROT, {"c0": 1.7e4}, model="rom", rom=path)
    assert np.allclose(again.force_step.values, hyper.force_step.values, rtol=1e-10, atol=1e-10)
    assert set(plain.data_vars) >= {"force", "volume_zp", "volume_op", "delta", "displacement"}
    bad = tmp_path / "bad.npz"
    bad.write_bytes(path.read_bytes()[:200])
    from oomech.errors import InputError
    with pytest.raises(InputError):
        modelfile.load_galerkin(bad)


def test_one_ecsw_training_serves_several_tolerances(rom):
    # the training runs once; a looser tolerance keeps no more elements and a larger
    # residual, each meets its tolerance, and neither the training nor the ROM is modified
    small = rom.truncated(6, 6, 2)
    tr = galerkin.ecsw_training(small, [{"c0": C0[0]}], protocol=PROT)
    G0 = tr.G.copy()
    loose, tight = galerkin.sampled(small, tr, 1e-1), galerkin.sampled(small, tr, 1e-3)
    el, et = loose.meta["ecsw"], tight.meta["ecsw"]
    assert el["residual"] <= 1e-1 and et["residual"] <= 1e-3 and el["residual"] > et["residual"]
    assert el["zp_sampled"] + el["op_sampled"] < et["zp_sampled"] + et["op_sampled"]
    assert np.array_equal(tr.G, G0) and not small.hyper_reduced
    # the sampled ROM says which training runs stopped early (here: none)
    assert tr.failed == () and el["training_failed"] == []
    import dataclasses
    failed = galerkin.sampled(small, dataclasses.replace(tr, failed=("Newton did not converge",)), 1e-1)
    assert failed.meta["ecsw"]["training_failed"] == ["Newton did not converge"]
    from oomech.errors import InputError
    with pytest.raises(InputError, match="reduced dofs"):
        galerkin.sampled(rom, tr, 1e-2)


def test_rom_integrates_with_the_solver_table_of_its_snapshots():
    # snapshots of the FOM with the fibre update in 4 sub-steps: the ROM records that table
    # and, on the FOM's steps, reproduces a training run only when it uses it too
    table = SOLVER | {"viscous_substeps": 4}
    runs = {c0: simulate("compression", PROT, Parameters({"c0": c0}), mesh="coarse", fields=True, solver=table)
            for c0 in C0}
    rom = galerkin.reduce(_snapshots(runs, table), energy=1.0 - 1e-12, max_modes=(80, 40, 10))
    assert rom.level == "coarse" and rom.meta["fom_solver"] == table
    ref = runs[C0[0]]
    same = galerkin.simulate(rom, protocol=PROT, params={"c0": C0[0]}, step_times=ref.step_time.values)
    other = galerkin.simulate(rom, protocol=PROT, params={"c0": C0[0]}, step_times=ref.step_time.values,
                              solver=SOLVER)
    assert same.attrs["viscous_substeps"] == 4 and other.attrs["viscous_substeps"] == 1
    assert _force_error(same, ref) < 1e-4
    assert _force_error(other, ref) > 10 * _force_error(same, ref)


def test_a_sample_off_the_mesh_is_refused_by_name(rom):
    from oomech.errors import InputError

    bad = rom.with_sampling(np.array([10 ** 6]), np.ones(1), np.array([0]), np.ones(1), sampling="point")
    with pytest.raises(InputError, match="zp_rows"):
        galerkin.simulate(bad, protocol=PROT, params={"c0": 1.7e4})
    with pytest.raises(InputError, match="sampling"):
        rom.with_sampling(np.array([0]), np.ones(1), np.array([0]), np.ones(1), sampling="facet")
