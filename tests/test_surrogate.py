"""Neural surrogate: train/predict round trip on a toy campaign, file safety, box, spread."""
import json
import zipfile

import numpy as np
import pytest

from oomech.datasets import store
from oomech.errors import InputError
from oomech.surrogate import curvepod, curves, metrics, modelfile, network, train

FAST = train.TrainOptions(config=network.TrainConfig(members=5, hidden=(64, 64), max_epochs=1500, patience=300))


@pytest.fixture(scope="module")
def toy(toy_campaign):
    return curves.from_campaign(store.open_campaign(toy_campaign))


@pytest.fixture(scope="module")
def trained(toy):
    return train.train(toy, FAST)


def test_curve_pod_is_exact_on_its_span_and_leaves_the_input_alone():
    rng = np.random.default_rng(0)
    Y = rng.standard_normal((30, 3)) @ rng.standard_normal((3, 50)) + 5.0
    Y0 = Y.copy()
    p = curvepod.fit_curve_pod(Y)
    assert np.array_equal(Y, Y0)
    assert p.modes == 3
    np.testing.assert_allclose(p.decode(p.encode(Y)), Y, atol=1e-10)
    np.testing.assert_allclose(p.basis @ p.basis.T, np.eye(3), atol=1e-12)
    const = curvepod.fit_curve_pod(np.ones((4, 7)))           # a constant block: the mean is exact
    np.testing.assert_allclose(const.decode(const.encode(np.ones((2, 7)))), 1.0)


def test_curve_pod_floor_and_absolute_truncation():
    """A block varying by 1e-6 (an incompressible OP's volume) is scaled by the floor, not
    by its own tiny RMS, and truncated at the absolute tolerance: what is discarded has
    an RMS below atol, and the modes kept are those above it."""
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 1.0, 60)
    amp = rng.standard_normal((40, 3)) * np.array([1e-4, 1e-5, 1e-8])
    Y = 1.0 + amp @ np.vstack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t), np.sin(6 * np.pi * t)])
    p = curvepod.fit_curve_pod(Y, max_modes=40, floor=1e-3, atol=1e-6)
    assert p.scale == 1e-3
    assert p.modes == 2                              # the 1e-8 mode is below atol, the 1e-5 one is not
    assert np.sqrt(np.mean((p.decode(p.encode(Y)) - Y) ** 2)) <= 1e-6
    plain = curvepod.fit_curve_pod(Y, 1.0 - 1e-12, max_modes=40)   # relative criterion only: all 3 kept
    assert plain.modes == 3 and plain.scale < 1e-3
    with pytest.raises(ValueError, match="floor and atol"):
        curvepod.fit_curve_pod(Y, floor=-1.0)


def test_training_reaches_toy_accuracy_and_is_reproducible(toy, trained):
    t = trained.test
    assert t["force_nrmse"] < 0.01                 # held-out force NRMSE below 1 %
    assert t["volume_zp_max_error_pp"] < 0.3
    again = train.train(toy, FAST)
    for (W1, b1), (W2, b2) in zip(trained.model.ensemble.layers, again.model.ensemble.layers):
        assert np.array_equal(W1, W2) and np.array_equal(b1, b2)    # seeded: bit-identical


def test_train_does_not_modify_its_input(toy):
    before = {k: v.copy() for k, v in toy.blocks.items()}
    X = toy.X.copy()
    train.train(toy, train.TrainOptions(config=network.TrainConfig(members=2, hidden=(8,), max_epochs=5)))
    assert np.array_equal(X, toy.X) and all(np.array_equal(before[k], toy.blocks[k]) for k in before)


def test_predictions_are_the_members_curves_mean_and_spread(trained, toy):
    """The fused decoding (deviations from the mean coefficients, one product per block)
    gives what decoding every member's curves gives: their mean, their sample standard
    deviation (times the spread scale), and one member's curves on request. Predictions
    are float32 by default and agree with float64 to single precision; "auto" keeps
    float64 for small batches (finite differences) and float32 from 512 rows."""
    m = trained.model
    X = toy.X[:6]
    C = m.coefficients(X, precision="float64")
    pred = m.predict(X, check=False, precision="float64")
    one = m.predict(X, check=False, member=2, precision="float64")
    for key, pod, sl in zip(m.blocks, m.pods, m.slices):
        curves = pod.decode(C[:, :, sl])
        tol = 1e-10 * max(1.0, float(np.abs(curves).max()))
        np.testing.assert_allclose(pred[key], curves.mean(axis=0), rtol=0, atol=tol)
        np.testing.assert_allclose(one[key], curves[2], rtol=0, atol=tol)
        sd = curves.std(axis=0, ddof=1) * m.spread_scale.get(key[1], 1.0)
        np.testing.assert_allclose(pred[key + ("std",)], sd, rtol=1e-8, atol=tol)
        np.testing.assert_allclose(one[key + ("std",)], sd, rtol=1e-8, atol=tol)
    single = m.predict(X, check=False)
    auto_small = m.predict(X, check=False, precision="auto")
    big = np.repeat(X, 100, axis=0)                  # 600 rows
    auto_big = m.predict(big, check=False, precision="auto")
    for key in m.blocks:
        assert single[key].dtype == np.float32 and auto_big[key].dtype == np.float32
        assert auto_small[key].dtype == np.float64
        np.testing.assert_array_equal(auto_small[key], pred[key])
        scale = max(float(np.abs(pred[key]).max()), 1.0)
        np.testing.assert_allclose(single[key], pred[key], rtol=0, atol=1e-5 * scale)
        np.testing.assert_allclose(single[key + ("std",)], pred[key + ("std",)], rtol=0, atol=1e-5 * scale)
        np.testing.assert_allclose(auto_big[key][::100], pred[key], rtol=0, atol=1e-5 * scale)
    with pytest.raises(InputError, match="precision"):
        m.predict(X, precision="half")


def test_ensemble_outputs_do_not_depend_on_the_chunking(trained, toy):
    """Large batches go through the layers in chunks of rows: any chunk size gives every
    row the outputs of the reference forward pass (the layers applied to all rows at once,
    written out here) to round-off, in both precisions."""
    ens = trained.model.ensemble
    U = trained.model.box.to_unit(np.repeat(toy.X[:7], 3, axis=0))      # 21 rows
    h = np.broadcast_to(U, (ens.members,) + U.shape)
    for i, (W, b) in enumerate(ens.layers):
        h = h @ W + b
        if i < len(ens.layers) - 1:
            h = h / (1.0 + np.exp(-h))
    for chunk in (1, 4, 21, 1024):
        out64 = ens(U, "float64", chunk=chunk)
        np.testing.assert_allclose(out64, h, rtol=0, atol=1e-12 * max(1.0, float(np.abs(h).max())))
        out32 = ens(U, "float32", chunk=chunk)
        assert out32.dtype == np.float32
        np.testing.assert_allclose(out32, h, rtol=0, atol=1e-5 * max(1.0, float(np.abs(h).max())))


def test_training_forward_pass_is_the_prediction_arithmetic():
    """The torch pass that training differentiates (network.forward of
    network.glorot_layers) gives what the saved ensemble predicts with numpy; the draw is
    Glorot-uniform within its bound and seeded by the generator."""
    import torch

    sizes = (3, 16, 16, 5)
    params = network.glorot_layers(sizes, 4, generator=torch.Generator().manual_seed(1))
    again = network.glorot_layers(sizes, 4, generator=torch.Generator().manual_seed(1))
    assert all(torch.equal(a, b) for a, b in zip(params, again))
    for (a, b), W in zip(zip(sizes[:-1], sizes[1:]), params[::2]):
        assert W.shape == (4, a, b) and float(W.detach().abs().max()) <= np.sqrt(6.0 / (a + b))
    with torch.no_grad():                         # non-zero biases, so they are checked too
        for bias in params[1::2]:
            bias.normal_(generator=torch.Generator().manual_seed(2))
    U = np.random.default_rng(0).uniform(-1, 1, (9, 3))
    h = network.forward(params, torch.as_tensor(U)).detach().numpy()
    ens = network.Ensemble(tuple((W.detach().numpy(), b.detach().numpy()) for W, b in zip(params[::2], params[1::2])))
    assert h.shape == (4, 9, 5)
    np.testing.assert_allclose(ens(U, "float64"), h, rtol=0, atol=1e-12)


def test_save_load_gives_identical_predictions(trained, toy, tmp_path):
    p = modelfile.save(trained.model, tmp_path / "m.npz")
    back = modelfile.load(p)
    a, b = trained.model.predict(toy.X[:7]), back.predict(toy.X[:7])
    for k in a:
        assert np.array_equal(a[k], b[k])
    assert back.meta["dataset_hash"] == toy.spec_hash
    assert back.meta["fom"] == {"mesh": toy.spec["mesh"], "solver": {}, "steps": {},    # the FOM it emulates
                                "revision": toy.fom_revision}


def test_dataset_schema_matches_the_fom(trained, toy):
    from oomech import api
    vals = dict(zip(toy.box.names, toy.X[0]))
    ds = api.simulate("compression", "relaxation", vals, model="surrogate", surrogate=trained.model)
    for v in ("delta", "displacement", "force", "volume_zp", "volume_op"):
        assert v in ds and "units" in ds[v].attrs and "long_name" in ds[v].attrs
    assert np.allclose(np.diff(ds.time.values), 0.1)           # 10 Hz like the FOM
    # at a training point the grid values are the campaign's curve (to the fit accuracy)
    ref = toy.blocks[("compression_relaxation", "force")][0]
    assert np.max(np.abs(ds.force_step.values - ref)) < 0.02 * ref.max()
    # breakpoint times follow D: ramp end at 0.6 D / 5.25 um/s
    bp = trained.model.breakpoints["compression_relaxation"]
    assert ds.step_time.values[bp[1]] == pytest.approx(0.6 * vals["D"] / 5.25)
    assert ds.attrs["status"] == "ok" and ds.attrs["model"] == "surrogate"


def test_out_of_box_inputs_are_refused_or_flagged(trained, toy):
    vals = dict(zip(toy.box.names, toy.X[0])) | {"c0": 1e5}
    with pytest.raises(InputError, match="c0 = 100000 outside the training box"):
        trained.model.predict(vals)
    ds = trained.model.with_out_of_box("flag").to_dataset("compression", "relaxation", vals)
    assert "c0" in ds.attrs["out_of_box"]
    with pytest.raises(InputError, match="held at"):
        trained.model.predict(dict(zip(toy.box.names, toy.X[0])) | {"N": 16})
    with pytest.raises(InputError, match="available"):
        trained.model.to_dataset("indentation", "relaxation", dict(zip(toy.box.names, toy.X[0])))


def test_ensemble_spread_grows_away_from_the_data(tmp_path):
    """Train on samples with D < 140 only; the box reaches 150: the spread is larger there."""
    from conftest import make_toy_campaign
    cs = curves.from_campaign(store.open_campaign(make_toy_campaign(tmp_path / "c", samples=64, D_low=120.0)))
    near = cs.X[:, 2] < 135.0
    cs_near = cs.subset(near)
    m = train.train(cs_near, FAST).model
    x = np.median(cs_near.X, axis=0)
    inside, away = x.copy(), x.copy()
    away[2] = 150.0
    s_in = m.predict(inside)[("compression_relaxation", "force", "std")].max()
    s_out = m.predict(away)[("compression_relaxation", "force", "std")].max()
    assert s_out > 3 * s_in


def test_metrics_definitions():
    ref = np.array([[0.0, 10.0, 5.0]])
    pred = ref + np.array([[0.0, 1.0, 0.0]])
    assert metrics.force_nrmse(pred, ref)[0] == pytest.approx(np.sqrt(1 / 3) / 10)
    assert metrics.curve_errors(pred, ref, "force")[0] == pytest.approx(0.1)
    assert metrics.curve_errors(ref / 100 + 0.002, ref / 100, "volume_zp")[0] == pytest.approx(0.2)
    # blocks without forces (a volumes-only model) summarise with nan force metrics
    v = ref / 100
    s = metrics.summary({("a", "volume_zp"): v + 0.003}, {("a", "volume_zp"): v})
    assert s["volume_zp_max_error_pp"] == pytest.approx(0.3)
    assert np.isnan(s["force_nrmse"]) and np.isnan(s["force_max_error"])


def test_spread_calibration_of_gaussian_errors():
    """Errors drawn with the stated spread score RMS z 1 and 95.4 % within two spreads;
    a spread half as large as the errors' scores RMS z 2."""
    rng = np.random.default_rng(0)
    ref = {("a", "force"): rng.normal(size=(200, 50)), ("a", "volume_zp"): rng.normal(size=(200, 50))}
    sd = rng.uniform(0.5, 2.0, size=(200, 50))
    pred = {}
    for k, r in ref.items():
        pred[k] = r + sd * rng.normal(size=r.shape)
        pred[k + ("std",)] = sd if k[1] == "force" else 0.5 * sd
    c = metrics.spread_calibration(pred, ref)
    assert c["force"]["rms_z"] == pytest.approx(1.0, abs=0.02)
    assert c["force"]["within_2_spreads"] == pytest.approx(0.954, abs=0.01)
    assert c["force"]["median_error_to_spread"] == pytest.approx(1.0, abs=0.05)
    assert c["volume_zp"]["rms_z"] == pytest.approx(2.0, abs=0.04)


def test_spread_is_scaled_to_the_validation_errors(trained, toy, tmp_path):
    """Training scales the reported spread so that on the validation split the RMS of
    error / spread is 1; the factor travels with the file; a copy never changes the original."""
    m = trained.model
    # (a quantity predicted exactly, here the toy's constant OP volume, keeps factor 1)
    assert {"force", "volume_zp"} <= set(m.spread_scale) == set(m.meta["spread_scale"])
    va = toy.where("validation")
    cal = metrics.spread_calibration(m.predict(va.X, check=False, precision="float64"), va.blocks)
    for q, f in m.spread_scale.items():
        assert f == pytest.approx(m.meta["spread_calibration"]["validation_unscaled"][q]["rms_z"])
        assert cal[q]["rms_z"] == pytest.approx(1.0, rel=1e-6)
    plain = m.with_spread_scale({})
    k = ("compression_relaxation", "force", "std")
    np.testing.assert_allclose(m.predict(va.X, check=False, precision="float64")[k],
                               m.spread_scale["force"] * plain.predict(va.X, check=False, precision="float64")[k])
    assert m.spread_scale != {} and modelfile.load(modelfile.save(m, tmp_path / "m.npz")).spread_scale == m.spread_scale
    with pytest.raises(InputError, match=r"spread_scale\.force"):
        m.with_spread_scale({"force": -1.0})
    with pytest.raises(InputError, match="not an output quantity"):
        m.with_spread_scale({"pressure": 2.0})


def test_corrupted_or_foreign_model_files_are_rejected(trained, tmp_path):
    good = modelfile.save(trained.model, tmp_path / "m.npz")
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(good.read_bytes()[:2000])
    with pytest.raises(InputError, match="truncated or corrupted"):
        modelfile.load(trunc)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, a=np.ones(3))
    with pytest.raises(InputError, match="no header"):
        modelfile.load(foreign)
    other = tmp_path / "other.npz"
    np.savez(other, header=np.array(json.dumps({"format": "something-else"})))
    with pytest.raises(InputError, match="not an 'oomech-surrogate' file"):
        modelfile.load(other)
    # a pickled object array is never loaded (allow_pickle=False)
    pick = tmp_path / "pickle.npz"
    np.savez(pick, header=np.array([{"format": "oomech-surrogate"}], dtype=object))
    with pytest.raises(InputError):
        modelfile.load(pick)
    # shapes that do not chain are named
    with zipfile.ZipFile(good) as z:
        names = z.namelist()
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["layer0_W"] = arrays["layer0_W"][:, :1]
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays)
    with pytest.raises(InputError, match="network maps"):
        modelfile.load(bad)
    assert "header.npy" in names


def test_gp_baseline_runs_on_the_same_split(toy):
    predict, secs = train.gp_baseline(toy, FAST)
    te = toy.where("test")
    res = metrics.summary(predict(te.X), te.blocks)
    assert res["force_nrmse"] < 0.01 and secs > 0


def test_gp_gives_leading_modes_their_own_kernel():
    """The leading coefficients of a block get one GP each, the rest one shared GP; a
    shared kernel that must also fit rough trailing columns smooths the smooth leading
    ones (white noise absorbs them), the per-mode GPs do not."""
    from oomech.surrogate.gp import fit_gp
    rng = np.random.default_rng(0)
    U = rng.uniform(-1.0, 1.0, (60, 2))
    Ut = rng.uniform(-1.0, 1.0, (200, 2))
    smooth = lambda X: np.stack([np.sin(2.0 * X[:, 0]) + X[:, 1], np.cos(1.5 * X[:, 1]) * X[:, 0]], 1)   # noqa: E731
    C = np.concatenate([smooth(U), rng.standard_normal((60, 4))], axis=1)
    C0 = C.copy()
    per = fit_gp(U, C, [slice(0, 6)], per_mode=2)
    assert [(sl.start, sl.stop) for sl in per.slices] == [(0, 1), (1, 2), (2, 6)]
    np.testing.assert_array_equal(C, C0)                       # inputs untouched
    shared = fit_gp(U, C, [slice(0, 6)], per_mode=0)
    assert len(shared.gps) == 1
    err = lambda g: np.abs(g(Ut)[0][:, :2] - smooth(Ut)).max()   # noqa: E731
    mean, std = per(Ut)
    assert mean.shape == std.shape == (200, 6) and np.all(std >= 0)
    assert err(per) < 0.05 and err(per) < 0.5 * err(shared), (err(per), err(shared))


def test_cli_train_and_predict(toy_campaign, tmp_path, capsys):
    from oomech.cli import main
    out = tmp_path / "s.npz"
    assert main(["surrogate", "train", str(toy_campaign), "--out", str(out), "--members", "2", "--hidden", "32,32",
                 "--epochs", "300", "--quiet", "--metrics", str(tmp_path / "m.json")]) == 0
    assert out.exists() and (tmp_path / "s_learning.nc").exists() and (tmp_path / "s_learning.png").exists()
    assert json.loads((tmp_path / "m.json").read_text())["n_train"] > 0
    rc = main(["surrogate", "predict", str(out), "--set", "c0=2e4", "--set", "k_ref=6e-13", "--set", "D=140",
               "--protocol", "cyclic", "--out", str(tmp_path / "p.nc")])
    assert rc == 0 and "compression_cyclic: peak force" in capsys.readouterr().out
    assert main(["surrogate", "predict", str(out), "--set", "c0=1e6"]) == 2       # outside the box
    assert "c0 = 1e+06 outside the training box [10000, 40000]" in capsys.readouterr().err
    assert main(["surrogate", "predict", str(out), "--set", "c0=2e4", "--out-of-box", "flag"]) == 0  # D default in box
    assert main(["surrogate", "train", str(toy_campaign), "--out", str(tmp_path / "x.npz"), "--members", "0"]) == 2
    assert not (tmp_path / "x.npz").exists()


@pytest.mark.parametrize("power", [2.0, 4.0])
def test_the_training_loss_is_the_mean_error_to_the_loss_power(power):
    """From a given ensemble at a vanishing learning rate, the first epoch's training and
    validation losses are the mean of |error| ** loss_power over the outputs, per member
    (computed here in numpy from the start ensemble); powers outside [2, 16] are refused."""
    from oomech.errors import InputError

    rng = np.random.default_rng(5)
    U, C = rng.uniform(-1, 1, (12, 3)), rng.standard_normal((12, 4))
    Uv, Cv = rng.uniform(-1, 1, (5, 3)), rng.standard_normal((5, 4))
    start = network.train_ensemble(U, C, Uv, Cv, network.TrainConfig(members=2, hidden=(6,), max_epochs=3)).ensemble
    cfg = network.TrainConfig(members=2, hidden=(6,), max_epochs=1, lr=1e-14, lr_final=1e-14, loss_power=power)
    res = network.train_ensemble(U, C, Uv, Cv, cfg, init=start)
    want = (np.abs(start(U, "float64") - C) ** power).mean(axis=(1, 2))
    want_v = (np.abs(start(Uv, "float64") - Cv) ** power).mean(axis=(1, 2))
    np.testing.assert_allclose(res.train_loss[0], want, rtol=1e-10)
    np.testing.assert_allclose(res.val_loss[0], want_v, rtol=1e-10)
    for bad in (1.0, 17.0, True):
        with pytest.raises(InputError, match="loss_power"):
            network.TrainConfig(loss_power=bad).check()
