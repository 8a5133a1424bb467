"""Learned time warps: identity at zero logits, monotone, breakpoints fixed, numpy = torch,
a moving kink followed, and the warped surrogate's train / save / load round trip."""
import dataclasses

import numpy as np
import pytest

from oomech.datasets import store
from oomech.surrogate import curves, modelfile, network, train, warp

BPS = np.array([0, 12, 30])
P = 31


def test_zero_logits_are_the_identity_and_warps_keep_breakpoints_and_order():
    K = 5
    rng = np.random.default_rng(0)
    pos0 = warp.positions(np.zeros((2, 2 * K)), BPS, K, P)
    np.testing.assert_allclose(pos0, np.broadcast_to(np.arange(P, dtype=float), (2, P)), atol=1e-12)
    pos = warp.positions(3.0 * rng.standard_normal((7, 2 * K)), BPS, K, P)
    assert np.all(np.diff(pos, axis=-1) > 0)                     # monotone
    np.testing.assert_allclose(pos[:, BPS], np.broadcast_to(BPS.astype(float), (7, 3)), atol=1e-12)
    R = rng.standard_normal((7, P))
    np.testing.assert_allclose(warp.read_at(R, pos0[:1].repeat(7, 0)), R, atol=1e-12)


def test_numpy_and_torch_agree_and_torch_is_differentiable():
    torch = pytest.importorskip("torch")
    K = 4
    rng = np.random.default_rng(1)
    L = rng.standard_normal((3, 5, 2 * K))
    R = rng.standard_normal((3, 5, P))
    Lt = torch.tensor(L, requires_grad=True)
    Rt = torch.tensor(R, requires_grad=True)
    pt = warp.positions_torch(Lt, BPS, K, P)
    np.testing.assert_allclose(pt.detach().numpy(), warp.positions(L, BPS, K, P), atol=1e-12)
    V = warp.read_at_torch(Rt, pt)
    np.testing.assert_allclose(V.detach().numpy(), warp.read_at(R, warp.positions(L, BPS, K, P)), atol=1e-12)
    V.sum().backward()
    assert torch.isfinite(Lt.grad).all() and Lt.grad.abs().sum() > 0
    # the analytic derivative of a linear curve read at a position is its slope: check one
    # logit's gradient against a central difference of the numpy implementation
    h, idx = 1e-6, (0, 0, 1)
    Lp, Lm = L.copy(), L.copy()
    Lp[idx] += h
    Lm[idx] -= h
    fd = (warp.read_at(R, warp.positions(Lp, BPS, K, P)).sum(axis=-1)
          - warp.read_at(R, warp.positions(Lm, BPS, K, P)).sum(axis=-1))[0, 0] / (2 * h)
    assert abs(Lt.grad[idx].item() - fd) < 1e-6 * max(1.0, abs(fd))


READERS = [warp.Reader, pytest.param(warp.CompiledReader, marks=pytest.mark.skipif(
    warp.compiled() is None, reason="numba not installed"))]


@pytest.mark.parametrize("kind", READERS)
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_the_chunked_reader_reads_what_positions_and_read_at_read(dtype, kind):
    """The prediction's reader (work arrays made once, the end point repeated in place of
    a clamp, several grids side by side), numpy or compiled, gives read_at at positions,
    in its own dtype, for fewer rows than it holds, at the identity warp and where a
    segment's pieces collapse onto its end."""
    K, n = 4, 9
    rng = np.random.default_rng(3)
    L = 3.0 * rng.standard_normal((n, 2 * K))
    L[0] = 0.0                                                   # identity
    L[1, :K] = [-40.0, -40.0, -40.0, 40.0]                      # first segment read near its end
    R = rng.standard_normal((n, P))
    ref = warp.read_at(R, warp.positions(L, BPS, K, P))
    # a second grid beside it (three segments, other points), read in the same pass
    bps2, P2 = (0, 3, 9, 16), 17
    L2 = 2.0 * rng.standard_normal((n, 3 * K))
    R2 = rng.standard_normal((n, P2))
    ref2 = warp.read_at(R2, warp.positions(L2, bps2, K, P2))
    reader = kind(n + 3, ((BPS, P), (bps2, P2)), K, dtype)
    for g, ref_curves in enumerate((R, R2)):
        c = reader.columns(g)
        reader.curves(n)[:, c] = np.concatenate([ref_curves, ref_curves[:, -1:]], axis=1)
    V = reader(np.concatenate([L, L2], axis=1).astype(dtype))
    assert V.dtype == dtype and V.shape == (n, P + P2)
    # float32 positions carry about one ulp of P: times the curves' largest slope
    slope = max(np.abs(np.diff(R)).max(), np.abs(np.diff(R2)).max())
    tol = 1e-12 if dtype is np.float64 else 4 * np.finfo(np.float32).eps * P * slope
    V1, V2 = V[:, reader.outputs(0)], V[:, reader.outputs(1)]
    np.testing.assert_allclose(V1, ref, atol=tol)
    np.testing.assert_allclose(V2, ref2, atol=tol)
    np.testing.assert_allclose(V1[0], R[0], atol=tol)
    np.testing.assert_allclose(V1[:, BPS], R[:, BPS], atol=tol)   # breakpoints stay put
    np.testing.assert_allclose(V2[:, bps2], R2[:, bps2], atol=tol)
    with pytest.raises(ValueError, match="at most 12 rows"):
        reader(np.zeros((13, 5 * K), dtype))


def test_the_reader_is_compiled_where_numba_is_and_not_when_switched_off(monkeypatch):
    grids = ((BPS, P),)
    assert type(warp.reader(10, grids, 4)) is (warp.Reader if warp.compiled() is None else warp.CompiledReader)
    if warp.compiled() is not None:          # a NaN logit reads NaN on its segment, never out of the row
        r = warp.CompiledReader(2, grids, 4)
        r.curves(2)[:] = 1.0
        L = np.zeros((2, 8), np.float32)
        L[1, 5] = np.nan
        V = r(L)
        assert np.all(V[0] == 1) and np.all(np.isnan(V[1, BPS[1]:])) and np.all(V[1, :BPS[1]] == 1)
    monkeypatch.setenv("OOMECH_NO_JIT", "1")
    assert warp.compiled() is None and type(warp.reader(10, grids, 4)) is warp.Reader


def test_small_readers_are_reused_within_a_thread_only():
    import threading
    grids = ((BPS, P),)
    a = warp.reader(10, grids, 4)
    assert warp.reader(10, grids, 4) is a                        # same thread, same shape
    assert warp.reader(10, grids, 4, np.float64) is not a
    other = []
    t = threading.Thread(target=lambda: other.append(warp.reader(10, grids, 4)))
    t.start()
    t.join()
    assert other[0] is not a                                      # threads never share buffers
    big = warp.CACHED_READER_POINTS // (P + 1) + 1
    assert warp.reader(big, grids, 4) is not warp.reader(big, grids, 4)


def test_a_warp_moves_a_kink_that_no_fixed_time_blend_can():
    """Two curves with a step at different times: their average has two half steps (an
    error of 1/2 against either), while a warp of the first moves its step onto the
    second's exactly, which is what the warped decoder lets the network do per sample."""
    t = np.arange(P, dtype=float)
    a, b = np.where(t >= 16.0, 1.0, 0.0), np.where(t >= 22.0, 1.0, 0.0)
    assert np.abs(0.5 * (a + b) - b).max() == pytest.approx(0.5)
    # second segment [12, 30] in 2 pieces: point 22 lies 1/9 into the second piece, so
    # with the first piece's weight w0 it reads position 12 + 18 (w0 8/9 + 1/9) = 14 + 16 w0,
    # which is a's step (16) for w0 = 1/8; point 21 (the knot) reads 12 + 18 w0 = 14.25
    K, w0 = 2, 0.125
    logits = np.array([0.0, 0.0, np.log(w0), np.log(1 - w0)])
    pos = warp.positions(logits[None], BPS, K, P)[0]
    assert pos[22] == pytest.approx(16.0) and pos[21] == pytest.approx(14.25)
    np.testing.assert_allclose(warp.read_at(a[None], pos[None])[0], b, atol=1e-12)


def test_layout_selects_blocks_by_quantity_or_by_tag_and_quantity():
    blocks = (("a", "force"), ("a", "volume_zp"), ("b", "force"), ("b", "volume_zp"))
    bps = {"a": [0, 5, 9], "b": [0, 3, 6, 9]}
    assert warp.layout(blocks, bps, ("volume_zp",), 4, start=10) == ((1, slice(10, 18)), (3, slice(18, 30)))
    assert warp.layout(blocks, bps, ("b/volume_zp",), 4, start=7) == ((3, slice(7, 19)),)
    assert warp.layout(blocks, bps, ("volume_zp",), 0, start=7) == ()


@pytest.fixture(scope="module")
def toy(toy_campaign):
    return curves.from_campaign(store.open_campaign(toy_campaign))


WARPED = train.TrainOptions(config=network.TrainConfig(members=3, hidden=(32, 32), max_epochs=300, patience=100),
                            warp_knots=4)


@pytest.fixture(scope="module")
def warped(toy):
    return train.train(toy, WARPED)


def test_warped_training_predicts_and_round_trips_through_the_file(warped, toy, tmp_path):
    m = warped.model
    assert m.warp_knots == 4 and m.warp_quantities == train.TrainOptions().warp_quantities
    assert [m.blocks[b] for b, _ in m.warp_layout] == [("compression_relaxation", "volume_zp")]
    p = m.predict(toy.X[:4], spread=True, check=False, precision="float64")
    assert all(np.all(np.isfinite(v)) for v in p.values())
    # the warped blocks are the members' warped curves' mean: recompute by hand
    C, logits = m._outputs(toy.X[:4], "float64")
    b, lsl = m.warp_layout[0]
    key, pod = m.blocks[b], m.pods[b]
    R = pod.mean + pod.scale * (C[:, :, m.slices[b]] @ pod.basis)
    V = warp.read_at(R, warp.positions(logits[..., lsl], m.breakpoints[key[0]], 4, pod.mean.size))
    np.testing.assert_allclose(p[key], V.mean(0), atol=1e-12)
    np.testing.assert_allclose(p[key + ("std",)], V.std(0, ddof=1) * m.spread_scale.get("volume_zp", 1.0),
                               rtol=1e-10, atol=1e-14)
    # every block that is not warped: the members' decoded curves' mean and spread
    for j in set(range(len(m.blocks))) - {b}:
        q, pj = m.blocks[j][1], m.pods[j]
        Rj = pj.mean + pj.scale * (C[:, :, m.slices[j]] @ pj.basis)
        np.testing.assert_allclose(p[m.blocks[j]], Rj.mean(0), rtol=1e-12, atol=1e-12 * np.abs(Rj).max())
        np.testing.assert_allclose(p[m.blocks[j] + ("std",)], Rj.std(0, ddof=1) * m.spread_scale.get(q, 1.0),
                                   rtol=1e-9, atol=1e-12 * np.abs(Rj).max())
    # one member alone has no spread, on the warped block too
    one = dataclasses.replace(m, ensemble=network.Ensemble(tuple((W[:1], c[:1]) for W, c in m.ensemble.layers)))
    p1 = one.predict(toy.X[:4], spread=True, check=False, precision="float64")
    assert all(np.all(p1[k + ("std",)] == 0) for k in m.blocks)
    np.testing.assert_allclose(p1[key], V[0], atol=1e-12)
    path = modelfile.save(m, tmp_path / "warped.npz")
    back = modelfile.load(path)
    assert back.warp_knots == 4 and back.warp_layout == m.warp_layout
    q = back.predict(toy.X[:4], spread=True, check=False, precision="float64")
    assert all(np.array_equal(p[k], q[k]) for k in p)


def test_warped_training_is_seeded_and_no_worse_than_its_start(warped, toy):
    again = train.train(toy, WARPED)
    for (W1, b1), (W2, b2) in zip(warped.model.ensemble.layers, again.model.ensemble.layers):
        assert np.array_equal(W1, W2) and np.array_equal(b1, b2)
    assert warped.test["volume_zp_max_error_pp"] < 5.0 and warped.test["force_nrmse"] < 0.05


def test_bad_warp_options_are_refused(toy):
    from oomech.errors import InputError
    with pytest.raises(InputError, match="warp_knots"):
        train.train(toy, train.TrainOptions(warp_knots=-1))
    with pytest.raises(InputError, match="warp_quantities"):
        train.train(toy, train.TrainOptions(warp_knots=2, warp_quantities=("pressure",)))


def test_continuing_from_a_model_starts_exactly_where_it_stopped(warped, toy):
    """Training from ``start``: the cycle's ZP block, warped now and not in ``start``,
    begins at the identity warp, so after one step of a vanishing learning rate the
    curves are ``start``'s, also where a warped block's logits move to other columns."""
    start = warped.model
    cfg = network.TrainConfig(members=3, hidden=(32, 32), max_epochs=1, lr=1e-14, lr_final=1e-14)
    opts = train.TrainOptions(config=cfg, warp_knots=4, warp_quantities=("volume_zp",))
    more = train.train(toy, opts, start=start).model
    assert [more.blocks[b] for b, _ in more.warp_layout] == [("compression_relaxation", "volume_zp"),
                                                             ("compression_cyclic", "volume_zp")]
    a = start.predict(toy.X, spread=False, check=False, precision="float64")
    b = more.predict(toy.X, spread=False, check=False, precision="float64")
    for k in start.blocks:
        np.testing.assert_allclose(b[k], a[k], rtol=0, atol=1e-9 * max(1.0, float(np.abs(a[k]).max())))
    # a start that warped the cycle only: its logits move behind the relaxation's
    quick = network.TrainConfig(members=3, hidden=(32, 32), max_epochs=5, lr=3e-2)
    cyc = train.train(toy, train.TrainOptions(config=quick, warp_knots=4,
                                              warp_quantities=("compression_cyclic/volume_zp",))).model
    b_c, s_c = cyc.warp_layout[0]
    W = cyc.ensemble.layers[-1][0]
    assert np.abs(W[..., s_c]).max() > 1e-4                  # the warp moved off the identity
    both = train.train(toy, opts, start=cyc).model
    assert dict(both.warp_layout)[b_c].start > s_c.start
    a = cyc.predict(toy.X, spread=False, check=False, precision="float64")
    b = both.predict(toy.X, spread=False, check=False, precision="float64")
    for k in cyc.blocks:
        np.testing.assert_allclose(b[k], a[k], rtol=0, atol=1e-9 * max(1.0, float(np.abs(a[k]).max())))
    from oomech.errors import InputError
    with pytest.raises(InputError, match="start"):        # another width
        train.train(toy, train.TrainOptions(config=network.TrainConfig(members=3, hidden=(16, 16), max_epochs=1),
                                            warp_knots=4), start=start)
    with pytest.raises(InputError, match="start"):        # its warps left out
        train.train(toy, train.TrainOptions(config=cfg, warp_knots=4, warp_quantities=("compression_cyclic/volume_zp",)),
                    start=start)
    with pytest.raises(InputError, match="start"):        # another number of pieces
        train.train(toy, train.TrainOptions(config=cfg, warp_knots=2), start=start)


def test_ensemble_with_outputs_moves_columns_and_zeroes_the_new_ones(warped):
    ens = warped.model.ensemble
    k = ens.layers[-1][0].shape[-1]
    cols = np.arange(k) + 2
    wide = ens.with_outputs(k + 5, cols)
    U = np.random.default_rng(0).uniform(-1, 1, (4, ens.layers[0][0].shape[1]))
    a, b = ens(U, "float64"), wide(U, "float64")
    np.testing.assert_array_equal(b[..., cols], a)
    assert not np.any(b[..., [0, 1, k + 2, k + 3, k + 4]])
    with pytest.raises(ValueError, match="columns"):
        ens.with_outputs(k, cols)


def test_a_batch_split_between_threads_predicts_what_one_thread_does(warped, toy, monkeypatch):
    """Rows split between threads (single-threaded BLAS each) give one thread's curves,
    spreads and single-member curves, as views of one array; bad workers or members are
    refused by name."""
    from oomech.errors import InputError
    from oomech.surrogate import model as model_mod

    threadpoolctl = pytest.importorskip("threadpoolctl")

    def blas_threads():
        return [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]
    before = blas_threads()
    m = warped.model
    X = np.repeat(toy.X[:7], 3, axis=0)                          # 21 rows
    monkeypatch.setattr(model_mod, "PARALLEL_ROWS", 4)
    assert model_mod.prediction_threads(len(X), workers=3) == 3
    assert model_mod.prediction_threads(len(X), workers=1) == 1
    for kw in ({}, {"member": 1}):
        one = m.predict(X, check=False, precision="float64", workers=1, **kw)
        split = m.predict(X, check=False, precision="float64", workers=3, **kw)
        assert set(one) == set(split)
        for k in one:
            np.testing.assert_allclose(split[k], one[k], rtol=0, atol=1e-12 * max(1.0, float(np.abs(one[k]).max())))
    assert blas_threads() == before                               # the BLAS limit is undone
    first, *rest = (v for k, v in split.items() if len(k) == 2)
    assert first.base is not None and all(v.base is first.base for v in rest)
    with pytest.raises(InputError, match="workers"):
        m.predict(X, check=False, workers=0)
    with pytest.raises(InputError, match="member"):
        m.predict(X, check=False, member=m.ensemble.members)


# -- residual warps ---------------------------------------------------------------------

def test_residual_layout_sits_behind_the_logits_and_caps_the_smooth_modes():
    blocks = (("a", "force"), ("a", "volume_zp"), ("b", "force"), ("b", "volume_zp"))
    modes = (5, 12, 4, 3)
    assert warp.residual_layout(blocks, modes, ("volume_zp",), 8, 4, start=40) == ((1, slice(40, 48)),
                                                                                   (3, slice(48, 51)))
    assert warp.residual_layout(blocks, modes, ("b/volume_zp",), 2, 4, start=7) == ((3, slice(7, 9)),)
    assert warp.residual_layout(blocks, modes, ("volume_zp",), 8, 0, start=7) == ()


RESIDUAL = train.TrainOptions(config=network.TrainConfig(members=3, hidden=(32, 32), max_epochs=200, patience=100),
                              warp_knots=4, residual_warp_quantities=("compression_cyclic/volume_zp",),
                              smooth_modes=3)


@pytest.fixture(scope="module")
def residual(toy):
    return train.train(toy, RESIDUAL)


def test_residual_warp_is_a_smooth_part_plus_a_warped_rest_in_numpy_and_torch(residual, toy, tmp_path):
    """A residual-warped block is mean + c1 Phi1 + (c Phi read at the warped positions),
    per member: recomputed by hand (numpy) and by the torch head that training
    differentiates; the whole-warped relaxation is unchanged; the file round-trips it."""
    import torch

    m = residual.model
    cyc, rel = ("compression_cyclic", "volume_zp"), ("compression_relaxation", "volume_zp")
    assert m.residual_quantities == RESIDUAL.residual_warp_quantities and m.smooth_modes == 3
    assert {m.blocks[b] for b, _ in m.warp_layout} == {cyc, rel}
    (b, ssl), = m.residual_layout
    assert m.blocks[b] == cyc and ssl.stop - ssl.start == 3 and ssl.start == max(s.stop for _, s in m.warp_layout)
    assert m.ensemble.layers[-1][0].shape[-1] == m.n_outputs == ssl.stop
    X = toy.X[:5]
    C, H = m._outputs(X, "float64")
    pod, lsl = m.pods[b], dict(m.warp_layout)[b]
    assert np.abs(H[..., ssl]).max() > 0 and np.abs(H[..., lsl]).max() > 0     # both trained off zero
    pos = warp.positions(H[..., lsl], m.breakpoints[cyc[0]], 4, pod.mean.size)
    V = pod.mean + pod.scale * (np.sqrt(pod.mean.size) * H[..., ssl] @ pod.basis[:3]
                                + warp.read_at(C[:, :, m.slices[b]] @ pod.basis, pos))
    p = m.predict(X, spread=True, check=False, precision="float64")
    np.testing.assert_allclose(p[cyc], V.mean(0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(p[cyc + ("std",)], V.std(0, ddof=1) * m.spread_scale.get("volume_zp", 1.0),
                               rtol=1e-10, atol=1e-14)
    for i in range(m.ensemble.members):
        np.testing.assert_allclose(m.predict(X, spread=False, check=False, member=i, precision="float64")[cyc],
                                   V[i], rtol=0, atol=1e-12)
    # the torch head on the same outputs gives the training targets' columns of each member
    head, n_out = train._warp_head(m.blocks, m.pods, m.coef_scale, m.breakpoints, m.warp_layout,
                                   m.residual_layout, m.warp_knots)
    assert n_out == m.n_outputs
    T = head(torch.as_tensor(H)).numpy()
    a = sum(m.pods[j].modes if j not in dict(m.warp_layout) else m.pods[j].mean.size for j in range(b))
    cols = T[..., a:a + pod.mean.size]
    np.testing.assert_allclose(pod.mean + pod.scale * np.sqrt(pod.mean.size) * cols, V, rtol=0, atol=1e-10)
    back = modelfile.load(modelfile.save(m, tmp_path / "residual.npz"))
    assert back.residual_layout == m.residual_layout and back.smooth_modes == 3
    q = back.predict(X, spread=True, check=False, precision="float64")
    assert all(np.array_equal(p[k], q[k]) for k in p)


@pytest.mark.skipif(warp.compiled() is None, reason="numba not installed")
@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_the_compiled_reduction_predicts_what_numpy_does(residual, toy, monkeypatch, precision):
    """The members' warped curves read and reduced in one compiled pass (mean, one
    member, spread; a residual and a whole-warped block) against the numpy passes, on a
    batch that spans several chunks."""
    import functools

    from oomech.surrogate.model import Surrogate

    m = residual.model
    assert {m.blocks[b][0] for b, _ in m.warp_layout} == {"compression_cyclic", "compression_relaxation"}
    X = toy.X[np.arange(40) % toy.n]
    points = sum(p.mean.size for b, p in enumerate(m.pods) if b in m._warped_blocks)
    # three rows per chunk: the reduction's row offsets within a thread's rows
    monkeypatch.setattr(Surrogate, "_warped", functools.partialmethod(Surrogate._warped,
                                                                      chunk_points=3 * m.ensemble.members * points))
    tol = 1e-12 if precision == "float64" else 2e-6
    for member in (None, 1):
        got = m.predict(X, spread=True, check=False, precision=precision, member=member)
        with monkeypatch.context() as mp:
            mp.setenv("OOMECH_NO_JIT", "1")
            want = m.predict(X, spread=True, check=False, precision=precision, member=member)
        assert set(got) == set(want)
        for key in want:
            assert np.all(np.isfinite(got[key]))
            scale = np.abs(want[key if key[-1] != "std" else key[:2]]).max()     # the curve's size
            np.testing.assert_allclose(got[key], want[key], rtol=0, atol=tol * scale, err_msg=str((key, member)))
        warped = [m.blocks[b] for b, _ in m.warp_layout]
        assert all(np.abs(got[k + ("std",)]).max() > 0 for k in warped)          # the spread is there


def test_a_residual_warp_added_to_a_model_starts_exactly_where_it_stopped(warped, residual, toy):
    """At zero logits and zero smooth coefficients a residual warp is the plain POD
    expansion: continued from a model without it, the curves are that model's."""
    from oomech.errors import InputError

    start = warped.model
    cfg = network.TrainConfig(members=3, hidden=(32, 32), max_epochs=1, lr=1e-14, lr_final=1e-14)
    more = train.train(toy, train.TrainOptions(config=cfg, warp_knots=4, smooth_modes=3,
                                               residual_warp_quantities=("compression_cyclic/volume_zp",)),
                       start=start).model
    assert len(more.residual_layout) == 1
    a = start.predict(toy.X, spread=False, check=False, precision="float64")
    b = more.predict(toy.X, spread=False, check=False, precision="float64")
    for k in start.blocks:
        np.testing.assert_allclose(b[k], a[k], rtol=0, atol=1e-9 * max(1.0, float(np.abs(a[k]).max())))
    # and a residual model continues with its own smooth part in place
    again = train.train(toy, dataclasses.replace(RESIDUAL, config=cfg), start=residual.model).model
    a = residual.model.predict(toy.X, spread=False, check=False, precision="float64")
    b = again.predict(toy.X, spread=False, check=False, precision="float64")
    for k in start.blocks:
        np.testing.assert_allclose(b[k], a[k], rtol=0, atol=1e-9 * max(1.0, float(np.abs(a[k]).max())))
    with pytest.raises(InputError, match="start"):         # warped whole there, as a residual here
        train.train(toy, train.TrainOptions(config=cfg, warp_knots=4,
                                            residual_warp_quantities=("compression_relaxation/volume_zp",)),
                    start=start)
    with pytest.raises(InputError, match="start"):         # another number of smooth modes
        train.train(toy, dataclasses.replace(RESIDUAL, config=cfg, smooth_modes=2), start=residual.model)


def test_bad_residual_warp_options_are_refused(toy):
    from oomech.errors import InputError
    with pytest.raises(InputError, match="smooth_modes"):
        train.train(toy, train.TrainOptions(warp_knots=2, smooth_modes=0))
    with pytest.raises(InputError, match="residual_warp_quantities"):
        train.train(toy, train.TrainOptions(warp_knots=2, residual_warp_quantities=("pressure",)))


def test_the_committed_residual_warp_model_scores_what_it_records():
    """datasets/reference/gridded/surrogate_rwarp8.npz (the cycles' ZP curves warped as a
    residual, the relaxations' whole; docs/surrogate.md): its layout is that, and its
    recorded held-out metrics are its own, recomputed on the campaign's test split."""
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent / "datasets" / "reference" / "gridded"
    path, campaign = root / "surrogate_rwarp8.npz", root / "run" / "campaign.nc"
    if not (path.exists() and campaign.exists()):
        pytest.skip("the committed gridded campaign or model is absent")
    m = modelfile.load(path)
    cycles = {("compression_cyclic", "volume_zp"), ("indentation_cyclic", "volume_zp")}
    assert {m.blocks[b] for b, _ in m.residual_layout} == cycles and m.smooth_modes == 8
    assert {m.blocks[b] for b, _ in m.warp_layout} == cycles | {("compression_relaxation", "volume_zp"),
                                                                ("indentation_relaxation", "volume_zp")}
    cs = curves.from_campaign(store.open_campaign(campaign))
    assert m.meta["dataset_hash"] == cs.spec_hash
    te = cs.where("test")
    got = train.evaluate(m, te)
    for k in ("volume_zp_max_error_pp", "force_nrmse"):
        assert got[k] == pytest.approx(m.meta["test"][k], rel=1e-9)
    assert got["volume_zp_max_error_pp"] < 0.5            # below the fixed-grid models' 0.6 pp
    cyc = m.predict(te.X, spread=False, check=False, precision="float64")
    for k in cycles:                                      # the cycles meet the 0.3 pp goal on the test split
        assert 100.0 * np.abs(cyc[k] - te.blocks[k]).max() < 0.3
