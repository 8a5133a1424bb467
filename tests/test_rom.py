"""POD and the non-intrusive POD-regression ROM on a small FOM campaign with fields."""
import numpy as np
import pytest

from oomech.errors import InputError
from oomech.rom import modelfile, pod as pod_mod, regression

SPEC = """
[campaign]
name = "rom-tiny"
samples = 14
sampler = "sobol"
seed = 4
mesh = "coarse"
cases = ["compression"]
protocols = []
split = [0.72, 0.14, 0.14]
output_rate = 5.0
min_points = 8
hold_points = 8
hold_first = 0.05
fields_samples = 14
fields_snapshots = 9

[[protocol]]
kind = "relaxation"
rate = 20.0
delta = 0.15
hold = 2.0

[vary.c0]
low = 1.2e4
high = 2.2e4
scale = "log"

[vary.k_ref]
low = 5.0e-13
high = 9.0e-13
scale = "log"
"""


@pytest.fixture(scope="module")
def campaign_dir(tmp_path_factory):
    """(campaign folder with field snapshots, protocol label)"""
    from oomech.datasets import campaign, spec
    d = tmp_path_factory.mktemp("rom")
    (d / "spec.toml").write_text(SPEC)
    s = spec.load(d / "spec.toml")
    campaign.generate(s, d / "out", workers=2)
    return d / "out", s.protocols[0].label


@pytest.fixture(scope="module")
def snap(campaign_dir):
    return regression.load_snapshots(campaign_dir[0], "compression", campaign_dir[1])


def test_pod_leaves_its_input_alone_and_truncates_by_energy():
    rng = np.random.default_rng(1)
    X = rng.standard_normal((20, 4)) @ rng.standard_normal((4, 30))
    X0 = X.copy()
    r = pod_mod.pod(X, energy=1 - 1e-12)
    assert np.array_equal(X, X0) and r.k == 4
    np.testing.assert_allclose(r.reconstruct(r.project(X)), X, atol=1e-10)
    w = rng.uniform(0.5, 2.0, 30)
    rw = pod_mod.pod(X, energy=1 - 1e-12, weights=w)
    np.testing.assert_allclose((rw.modes * w) @ rw.modes.T, np.eye(rw.k), atol=1e-10)   # W-orthonormal
    assert pod_mod.pod(X, energy=0.5).k < 4


def test_training_parameters_come_back_to_the_projection_error(snap):
    m = regression.build(snap)
    tr = snap.where("train")
    e = regression.field_errors(m, tr)
    assert e["u_regression"] <= e["u_projection"] * (1 + 1e-6) + 1e-10
    out = regression.output_errors(m, tr)
    assert out["force_max_error"] < 1e-8


def test_held_out_error_is_small_and_falls_with_the_modes(snap):
    m = regression.build(snap)
    te = snap.where("test")
    errs = [regression.field_errors(regression.with_modes(m, k), te)["u_projection"] for k in (1, 2, 4)]
    assert errs[0] > errs[1] > errs[2]
    out = regression.output_errors(m, te)
    assert out["force_max_error"] < 0.05 and out["volume_zp_max_error_pp"] < 0.3


def test_rom_file_round_trip_and_fom_schema(snap, tmp_path):
    from oomech import api
    m = regression.build(snap)
    p = modelfile.save(m, tmp_path / "rom.npz")
    back = modelfile.load(p)
    for f in m.bases:                   # the energy kept comes back from the singular values
        assert back.bases[f].energy == pytest.approx(m.bases[f].energy, rel=1e-14) and m.bases[f].energy > 0.99
    x = snap.X[:2]
    a, b = m.predict(x), back.predict(x)
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=1e-12, atol=1e-14)
    vals = dict(zip(m.box.names, snap.X[0]))
    ds = api.simulate("compression", m.protocol["label"], vals, model="rom", rom=back, fields=True)
    for v in ("delta", "displacement", "force", "volume_zp", "volume_op"):
        assert v in ds and ds[v].attrs["units"]
    assert ds.u_r.shape == (m.points.size, m.n_u // 2)
    with pytest.raises(InputError, match="outside the training box"):
        api.simulate("compression", m.protocol["label"], vals | {"c0": 1e5}, model="rom", rom=back)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(p.read_bytes()[:500])
    with pytest.raises(InputError, match="truncated or corrupted"):
        modelfile.load(bad)


def test_singular_value_decay_and_energy_left_out():
    from oomech.reports.pod import decay
    rel, left = decay([4.0, 3.0, 0.0])
    np.testing.assert_allclose(rel, [1.0, 0.75, 0.0])
    np.testing.assert_allclose(left, [9.0 / 25.0, 0.0, 0.0], atol=1e-15)


def test_rom_build_command_writes_the_model_and_its_singular_value_decay(campaign_dir, tmp_path):
    """`oomech rom build` saves the POD-regression ROM and, beside it, the singular-value
    decay of its bases; the marked truncation is the energy rule's: the fewest modes that
    leave at most the tolerance (1e-8) of the snapshot energy out."""
    from oomech.cli import main
    from oomech.reports.pod import singular_value_figure
    d, label = campaign_dir
    out = tmp_path / "rom.npz"
    assert main(["rom", "build", str(d), "--protocol", label, "--out", str(out)]) == 0
    png = tmp_path / "rom.singular_values.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    m = modelfile.load(out)
    curves = singular_value_figure({f: (b.singular_values, b.k) for f, b in m.bases.items()}, tmp_path / "sv.png")
    for f, b in m.bases.items():
        k, rel, left = curves[f]
        assert rel[0] == 1.0 and np.all(np.diff(rel) <= 0) and np.all(np.diff(left) <= 1e-15), f
        assert left[b.k - 1] <= 1e-8 and (b.k == 1 or left[b.k - 2] > 1e-8), f
        assert 1.0 - left[b.k - 1] == pytest.approx(b.energy, abs=1e-12), f
    g = tmp_path / "galerkin.npz"          # the intrusive ROM's bases get the same figure
    assert main(["rom", "build", str(d), "--protocol", label, "--kind", "galerkin", "--out", str(g)]) == 0
    assert (tmp_path / "galerkin.singular_values.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_every_model_answers_in_one_schema(campaign_dir, snap):
    """The FOM, the POD regression ROM, the POD-Galerkin ROM and the surrogate, asked the
    same case through ``oomech.api.simulate``: the same core variables with the same units
    and long names, the same core and parameter attributes (and their values where the
    models share them), and only the attributes :data:`oomech.schema.MODEL_ATTRS` lists."""
    import dataclasses

    from oomech import api, schema
    from oomech.datasets import store
    from oomech.rom import galerkin
    from oomech.surrogate import curves, network, train
    from oomech.datasets.spec import load

    spec = load(campaign_dir[0].parent / "spec.toml")
    ps = spec.protocols[0]
    vals = dict(zip(snap.box.names, snap.X[0]))
    prot = dataclasses.replace(ps.build(142.71), name=ps.label)
    options = train.TrainOptions(config=network.TrainConfig(members=2, hidden=(16,), max_epochs=50, patience=20))
    sur = train.train(curves.from_campaign(store.open_campaign(campaign_dir[0] / "campaign.nc")), options).model
    runs = {"fom": api.simulate("compression", prot, vals, model="fom", mesh="coarse"),
            "rom": api.simulate("compression", prot, vals, model="rom", rom=regression.build(snap)),
            "rom-galerkin": api.simulate("compression", prot, vals, model="rom",
                                         rom=galerkin.reduce(snap, max_modes=(10, 6, 3))),
            "surrogate": api.simulate("compression", prot, vals, model="surrogate", surrogate=sur)}
    fom = runs["fom"]
    for name, ds in runs.items():
        for v in schema.CORE_VARIABLES:
            assert ds[v].attrs == fom[v].attrs, (name, v)
        params = {k for k in ds.attrs if k.startswith("param_")}
        assert params == {k for k in fom.attrs if k.startswith("param_")} and params
        assert set(schema.CORE_ATTRS) <= set(ds.attrs), name
        extra = set(ds.attrs) - set(schema.CORE_ATTRS) - params
        assert extra <= set(schema.MODEL_ATTRS[ds.attrs["model"]]), (name, extra - set(schema.MODEL_ATTRS[ds.attrs["model"]]))
        for k in ("case", "protocol", "D_um", "t_zp_um", "status", "Conventions"):
            assert ds.attrs[k] == fom.attrs[k], (name, k)
        assert schema.params_of(ds) == schema.params_of(fom), name
        np.testing.assert_allclose(ds.attrs["protocol_times"], fom.attrs["protocol_times"])
        assert all("units" in ds[v].attrs for v in ds.variables), name
