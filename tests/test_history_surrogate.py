"""The history surrogate's learning machinery (issue 49, item 2, first slice) on an analytic
stand-in: the hereditary toy response of conftest (a permeability-controlled relaxation
time, a stiffness from c0 and D) over random histories of a small class."""
import dataclasses

import numpy as np
import pytest
from conftest import toy_response

from oomech.datasets import grid
from oomech.errors import InputError
from oomech.fom.histories import HistoryClass
from oomech.surrogate import history as H
from oomech.surrogate.curves import InputBox

CLASS = HistoryClass(ramps_max=3, rate_min=5.0, rate_max=40.0, hold_max=20.0, delta_max=0.4, duration_max=60.0,
                     min_change=0.05, D_max=150.0)
RULE = grid.GridRule(rate=1.0, min_points=8, hold_points=8, hold_first=0.2)
NAMES = ("c0", "k_ref", "D")
BOX = InputBox(NAMES, np.array([1e4, 3e-13, 130.0]), np.array([4e4, 1.2e-12, 150.0]), np.array([True, True, False]))


def toy_histories(n, seed) -> H.Sequences:
    """n histories of CLASS at inputs uniform in BOX (c0 1e4-4e4 Pa and k_ref
    3e-13-1.2e-12 m^4/(N s) log-scaled, D 130-150 um), on their protocol-aligned grids."""
    rng = np.random.default_rng(seed)
    v = rng.random((n, 3))
    c0, k, D = 1e4 * 4 ** v[:, 0], 3e-13 * 4 ** v[:, 1], 130 + 20 * v[:, 2]
    u = BOX.to_unit(np.column_stack([c0, k, D]))
    ts, ds, outs = [], [], []
    for i in range(n):
        p = CLASS.draw(np.random.default_rng([seed, i]), D[i])
        t = grid.times(p, grid.unit_nodes(p, RULE))
        F, vz, vo = toy_response("history", t, p, c0[i], k[i], D[i])
        ts.append(t)
        ds.append(p(t))
        outs.append(np.column_stack([F, vz, vo]))
    return H.Sequences(("compression",), np.zeros(n, int), u, tuple(ts), tuple(ds), tuple(outs))


@pytest.fixture(scope="module")
def trained():
    cfg = H.HistoryConfig(members=1, hidden=48, max_epochs=200, patience=50)
    model, best = H.train(toy_histories(120, 1), toy_histories(20, 2), BOX, cfg,
                          history_class=dataclasses.asdict(CLASS), grid=dataclasses.asdict(RULE))
    return model, best


def test_the_recurrent_model_learns_a_hereditary_response_over_unseen_histories(trained):
    """Held-out histories (other draws, other inputs): median force NRMSE below 5 % of each
    curve's peak with 120 training histories (measured 2.9 %), and the relaxation over each
    hold of at least 5 s (its force drop, which only the history explains: the strain is
    constant, so a model blind to the history is 100 % off) within 40 % of the true drop in
    the median (measured 20 % over 12 holds)."""
    model, _ = trained
    te = toy_histories(20, 3)
    pred = model.predict(te)
    nrmse = [np.sqrt(np.mean((p[:, 0] - o[:, 0]) ** 2)) / np.max(np.abs(o[:, 0])) for p, o in zip(pred, te.outputs)]
    assert np.median(nrmse) < 0.05, nrmse
    assert all(p.shape == o.shape for p, o in zip(pred, te.outputs))
    drops = []
    for i in range(te.n):
        t, d = te.time[i], te.delta[i]
        D = float(BOX.from_unit(te.u[i:i + 1])[0, 2])
        for a, b, moving in CLASS.draw(np.random.default_rng([3, i]), D).segments():
            ia, ib = np.searchsorted(t, [a, b])
            if not moving and b - a >= 5.0 and d[ia] > 0.05:
                true = te.outputs[i][ia, 0] - te.outputs[i][ib, 0]
                drops.append(abs((pred[i][ia, 0] - pred[i][ib, 0]) / true - 1.0))
    assert len(drops) >= 5 and np.median(drops) < 0.4, drops


def test_a_model_file_round_trips_and_refuses_what_it_cannot_read(trained, tmp_path):
    model, _ = trained
    te = toy_histories(4, 5)
    path = model.save(tmp_path / "h.npz")
    again = H.load(path)
    for a, b in zip(model.predict(te), again.predict(te)):
        np.testing.assert_array_equal(a, b)
    assert again.names == NAMES and again.cases == ("compression",)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(path.read_bytes()[:200])
    with pytest.raises(InputError, match="model"):
        H.load(bad)
    with pytest.raises(InputError, match="cases"):
        model.predict(H.Sequences(("indentation",), te.case, te.u, te.time, te.delta, te.outputs))


def test_an_ensemble_gives_a_spread():
    cfg = H.HistoryConfig(members=2, hidden=8, max_epochs=3, patience=3)
    model, best = H.train(toy_histories(8, 1), toy_histories(4, 2), BOX, cfg)
    assert len(model.members) == 2 and len(best) == 2
    mean, sd = model.predict(toy_histories(3, 3), spread=True)
    assert all(np.all(s >= 0) for s in sd) and any(np.any(s > 0) for s in sd)
    assert all(m.shape == s.shape for m, s in zip(mean, sd))


def test_one_history_answers_in_the_run_schema_and_outside_ones_are_refused(trained):
    """``simulate(..., model="history")``: a history of the class at inputs in the box gives
    the common run Dataset (units on every variable, the spread beside each output, the
    force at the model's points equal to predict()'s); a case, an input or a history outside
    what the model learned is refused naming it."""
    from oomech.api import simulate
    from oomech.fom import protocol

    model, _ = trained
    p = protocol.Protocol("lab", np.array([0.0, 4.0, 14.0, 16.0]), np.array([0.0, 0.2, 0.2, 0.3]))
    ds = simulate("compression", p, {"c0": 2.0e4, "k_ref": 6e-13, "D": 140.0}, model="history", history=model)
    assert ds.attrs["model"] == "history" and ds.attrs["D_um"] == 140.0 and ds.attrs["param_c0"] == 2.0e4
    assert all("units" in ds[v].attrs for v in ds.variables) and "force_std" in ds
    u = BOX.to_unit(np.array([[2.0e4, 6e-13, 140.0]]))
    ts = ds.step_time.values
    one = H.Sequences(("compression",), np.zeros(1, int), u, (ts,), (p(ts),), (np.zeros((ts.size, 3)),))
    (ref,) = model.predict(one)
    np.testing.assert_allclose(ds.force_step.values, ref[:, 0], rtol=1e-6)
    # the common schema: the FOM's core variables and attributes, only the history model's own beside them
    from oomech import schema
    from oomech.fom.mesh import Geometry
    fom = simulate("compression", p, {"c0": 2.0e4, "k_ref": 6e-13}, model="fom", mesh="xcoarse",
                   geometry=Geometry(140.0, 14.43))
    for v in schema.CORE_VARIABLES:
        assert ds[v].attrs == fom[v].attrs, v
    params = {k for k in ds.attrs if k.startswith("param_")}
    assert params == {k for k in fom.attrs if k.startswith("param_")}
    assert set(ds.attrs) - set(schema.CORE_ATTRS) - params <= set(schema.MODEL_ATTRS["history"])
    assert schema.params_of(ds) == schema.params_of(fom)
    with pytest.raises(InputError, match="case"):
        simulate("indentation", p, {}, model="history", history=model)
    with pytest.raises(InputError, match="c0"):
        simulate("compression", p, {"c0": 1.0e5}, model="history", history=model)
    with pytest.raises(InputError, match="outside the history class: ramps at 0.7"):
        simulate("compression", protocol.Protocol("slow", np.array([0.0, 20.0]), np.array([0.0, 0.1])), {"D": 140.0},
                 model="history", history=model)
    with pytest.raises(InputError, match="nu"):
        simulate("compression", p, {"nu": 1e6}, model="history", history=model)


def _lab_target(tmp_path, name, rows, model=None, D=140.0, truth=(2.3e4, 5e-13), seed=4, noise=0.2):
    """A compression measurement under the protocol ``rows`` (time s, delta), written to
    ``tmp_path/name.txt``: force every 0.1 s with ``noise`` uN noise, ZP volume at six image
    times; the response is ``model``'s (a history model, at its own points, interpolated)
    or, without one, the toy's."""
    from oomech.api import simulate
    from oomech.calibration import targets as T
    from oomech.fom import protocol

    path = tmp_path / f"{name}.txt"
    path.write_text("".join(f"{a:g} {b:g}\n" for a, b in rows))
    p = protocol.from_file(str(path))
    t = np.arange(0.0, p.duration, 0.1)
    ti = np.linspace(0.0, p.duration, 6)
    if model is None:
        F, _, _ = toy_response("history", t, p, truth[0], truth[1], D)
        _, vz, vo = toy_response("history", ti, p, truth[0], truth[1], D)
    else:
        ds = simulate("compression", p, {"c0": truth[0], "k_ref": truth[1], "D": D}, model="history", history=model)
        ts = ds.step_time.values
        F = np.interp(t, ts, ds.force_step.values)
        vz, vo = np.interp(ti, ts, ds.volume_zp_step.values), np.interp(ti, ts, ds.volume_op_step.values)
    rng = np.random.default_rng(seed)
    return T.Target("compression", str(path), t, F + rng.normal(0.0, noise, t.size), ti, vz, vo, D, 14.43)


LAB = [(0, 0), (4.2, 0.3), (19.2, 0.3), (19.9, 0.35), (29.9, 0.35)]


def test_calibration_goes_through_the_history_model_when_the_protocol_is_in_its_class(trained, tmp_path):
    """A lab protocol none of the fixed-protocol surrogates knows (a ramp to 0.3 at 10 um/s,
    a 15 s hold, a second ramp to 0.35): the route takes the history model, and the search
    on it recovers the parameters of curves it made itself (c0 2.3e4 Pa, k_ref 5e-13):
    within 0.1 % without noise (measured 2e-6), and with 0.2 uN force noise inside the
    estimates' 95 % intervals, at force R^2 >= 0.99. A protocol outside the class (a ramp
    at 1 um/s) goes to the FOM, and the route says why."""
    from oomech.calibration import route, workflow

    model, _ = trained
    truth = {"c0": 2.3e4, "k_ref": 5e-13}
    clean = _lab_target(tmp_path, "lab_ramps", LAB, model=model, noise=0.0)
    assert route.choose(model, [clean]).name == "surrogate"
    res = workflow.run(model, [clean], free=("c0", "k_ref"), verify="none", numerical=False, starts=2)
    assert all(abs(res.values[k] / v - 1) < 1e-3 for k, v in truth.items()), res.values
    noisy = _lab_target(tmp_path, "lab_ramps", LAB, model=model)
    res = workflow.run(model, [noisy], free=("c0", "k_ref"), verify="none", numerical=False, starts=2)
    for e in res.estimates:
        assert e.interval[0] <= truth[e.name] <= e.interval[1], e
    assert res.quality_surrogate[noisy.tag]["r2_force"] >= 0.99
    slow = _lab_target(tmp_path, "slow", [(0, 0), (42.0, 0.3)])
    r = route.choose(model, [slow])
    assert r.name == "fom" and "ramps at 1 um/s" in r.reason, r.reason

def test_screening_under_a_lab_protocol_ranks_the_toys_inputs(trained):
    """Morris screening through the history model under a ramp-and-hold: the toy's peak
    force depends on c0 and D (A ~ c0^0.8 D^1.5, c0 over a factor 4, D over 15 %), so c0
    leads it; every observable comes with its units; a history outside the class, or
    none, is refused."""
    from oomech.calibration import screening
    from oomech.fom import protocol

    model, _ = trained
    p = protocol.Protocol("ramp_hold", np.array([0.0, 4.0, 24.0]), np.array([0.0, 0.3, 0.3]))
    ds = screening.screen(model, "morris", n=30, seed=1, protocol=p)
    mu = ds.mu_star.sel(observable="peak_force")
    assert str(mu.parameter.values[int(np.argmax(mu.values))]) == "c0", mu.values
    assert set(ds.observable.values) == {"peak_force", "final_force", "volume_zp_min", "volume_zp_final", "work"}
    assert ds.observable_units.sel(observable="work").item() == "pJ"
    with pytest.raises(InputError, match="outside the model's class"):
        screening.screen(model, "morris", n=4, protocol=protocol.Protocol("slow", np.array([0.0, 40.0]),
                                                                         np.array([0.0, 0.3])))
    with pytest.raises(InputError, match="protocol"):
        screening.screen(model, "morris", n=4)


def test_the_compiled_forward_pass_is_torchs_in_any_chunking(trained, monkeypatch):
    """Prediction runs each history over its own points only (compiled, numba) in chunks
    of similar lengths: on histories of different lengths it gives torch's padded forward
    pass to float32 round-off (1e-5 of the force scale), in the caller's order, whatever
    the chunk size."""
    model, _ = trained
    te = toy_histories(9, 6)
    assert len({t.size for t in te.time}) > 2
    ref = model.predict(te)
    monkeypatch.setattr(H, "PREDICT_CHUNK", 2)
    for a, b in zip(model.predict(te), ref):
        np.testing.assert_array_equal(a, b)
    monkeypatch.setenv("OOMECH_NO_JIT", "1")
    scale = max(np.max(np.abs(r[:, 0])) for r in ref)
    for a, b in zip(model.predict(te), ref):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-5 * scale)


def test_the_compiled_gates_exponential_is_exact_to_float32():
    """The forward pass's vectorised exp (2^n times a degree-6 Taylor polynomial) is within
    5e-7 relative of exp over the range the gates see, and saturates (no inf or NaN) where
    a pre-activation is huge: the sigmoid built on it reaches 0 and 1 (to 1e-30)."""
    J = pytest.importorskip("oomech.surrogate._history_jit")
    x = np.concatenate([np.linspace(-87.0, 88.0, 200001), [-1e30, -200.0, 200.0, 1e30]]).astype(np.float32)
    v = x.copy()
    bits = np.empty(x.size, np.int32)
    J._exp_into(v, x.size, bits, bits.view(np.float32))
    ref = np.exp(np.clip(x.astype(np.float64), -87.0, 88.0))
    assert np.all(np.isfinite(v))
    assert np.max(np.abs(v / ref - 1.0)) < 5e-7
    sig = 1.0 / (1.0 + v[-4:])                  # sigmoid(-x) at x = -1e30, -200, 200, 1e30
    np.testing.assert_allclose(sig, [1.0, 1.0, 0.0, 0.0], rtol=0, atol=1e-30)
