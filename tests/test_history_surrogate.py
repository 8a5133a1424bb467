"""The history surrogate's learning machinery (issue 49, item 2, first slice) on an analytic
stand-in: the hereditary toy response of conftest (a permeability-controlled relaxation
time, a stiffness from c0 and D) over random histories of a small class."""
import numpy as np
import pytest
from conftest import toy_response

from oomech.datasets import grid
from oomech.errors import InputError
from oomech.fom.histories import HistoryClass
from oomech.surrogate import history as H

CLASS = HistoryClass(ramps_max=3, rate_min=5.0, rate_max=40.0, hold_max=20.0, delta_max=0.4, duration_max=60.0,
                     min_change=0.05, D_max=150.0)
RULE = grid.GridRule(rate=1.0, min_points=8, hold_points=8, hold_first=0.2)
NAMES = ("c0", "k_ref", "D")


def toy_histories(n, seed) -> H.Sequences:
    """n histories of CLASS at inputs uniform in the unit box (c0 1e4-4e4 Pa and k_ref
    3e-13-1.2e-12 m^4/(N s) log-scaled, D 130-150 um), on their protocol-aligned grids."""
    rng = np.random.default_rng(seed)
    u = rng.random((n, 3))
    c0, k, D = 1e4 * 4 ** u[:, 0], 3e-13 * 4 ** u[:, 1], 130 + 20 * u[:, 2]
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
    model, best = H.train(toy_histories(120, 1), toy_histories(20, 2), NAMES, cfg)
    return model, best


def test_the_recurrent_model_learns_a_hereditary_response_over_unseen_histories(trained):
    """Held-out histories (other draws, other inputs): median force NRMSE below 5 % of each
    curve's peak with 120 training histories (measured 3.1 %; 200 histories and 300 epochs
    of a 64-wide network: 1.3 %), and the relaxation over each hold of at least 5 s (its
    force drop, which only the history explains: the strain is constant, so a model blind
    to the history is 100 % off) within 40 % of the true drop in the median (measured 23 %
    over 12 holds)."""
    model, _ = trained
    te = toy_histories(20, 3)
    pred = model.predict(te)
    nrmse = [np.sqrt(np.mean((p[:, 0] - o[:, 0]) ** 2)) / np.max(np.abs(o[:, 0])) for p, o in zip(pred, te.outputs)]
    assert np.median(nrmse) < 0.05, nrmse
    assert all(p.shape == o.shape for p, o in zip(pred, te.outputs))
    drops = []
    for i in range(te.n):
        t, d = te.time[i], te.delta[i]
        for a, b, moving in CLASS.draw(np.random.default_rng([3, i]), 130 + 20 * te.u[i, 2]).segments():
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
    model, best = H.train(toy_histories(8, 1), toy_histories(4, 2), NAMES, cfg)
    assert len(model.members) == 2 and len(best) == 2
    mean, sd = model.predict(toy_histories(3, 3), spread=True)
    assert all(np.all(s >= 0) for s in sd) and any(np.any(s > 0) for s in sd)
    assert all(m.shape == s.shape for m, s in zip(mean, sd))
