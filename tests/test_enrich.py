"""Adaptive enrichment: listed designs, the spec's TOML round trip, the greedy pick by
score, the thinning by weight, the error model, combining campaigns for training, and the
CLI path enrich -> generate -> train."""
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from oomech.datasets import enrich, sampling, spec as specmod, store
from oomech.errors import InputError
from oomech.surrogate import curves

from conftest import TOY_SPEC, make_toy_campaign


def toy_spec(samples=48, D_low=130.0):
    return specmod.parse(tomllib.loads(TOY_SPEC.format(samples=samples, D_low=D_low)))


LISTED = TOY_SPEC.format(samples=3, D_low=130.0).replace('sampler = "sobol"', 'sampler = "listed"') + """
[design]
c0 = [1.0e4, 2.0e4, 4.0e4]
k_ref = [3.0e-13, 6.0e-13, 1.2e-12]
D = [130.0, 140.0, 150.0]
"""


def test_listed_design_is_used_as_given():
    s = specmod.parse(tomllib.loads(LISTED))
    d = sampling.design(s)
    assert d["c0"].tolist() == [1e4, 2e4, 4e4] and d["D"].tolist() == [130.0, 140.0, 150.0]
    assert s.hash != specmod.parse(tomllib.loads(LISTED.replace("2.0e4", "2.5e4"))).hash
    # a spec without a design keeps the hash it had before designs existed
    assert "design" not in toy_spec().as_dict()


@pytest.mark.parametrize("edit, field", [
    (lambda t: t.replace("c0 = [1.0e4, 2.0e4, 4.0e4]", "c0 = [1.0e4, 2.0e4]"), "design.c0"),
    (lambda t: t.replace("2.0e4", "5.0e4"), "design.c0[1]"),
    (lambda t: t.replace("D = [130.0, 140.0, 150.0]", "D = [130.0, 140.0, 150.0]\nnu = [1, 2, 3]"), "design.nu"),
    (lambda t: t.replace("k_ref = [3.0e-13, 6.0e-13, 1.2e-12]\n", ""), "design.k_ref"),
    (lambda t: t[:t.index("[design]")], "design"),
    (lambda t: t.replace('sampler = "listed"', 'sampler = "sobol"'), "design"),
])
def test_bad_designs_name_the_field(edit, field):
    with pytest.raises(InputError) as e:
        specmod.parse(tomllib.loads(edit(LISTED)))
    assert e.value.field == field


def test_reference_specs_round_trip_through_toml():
    from pathlib import Path
    root = Path(__file__).resolve().parents[1] / "datasets" / "reference"
    files = sorted(root.glob("**/*.toml"))
    assert len(files) >= 5
    for f in files:
        s = specmod.load(f)
        back = specmod.parse(tomllib.loads(specmod.dumps(s)))
        assert back == s and back.hash == s.hash, f


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 6), seed=st.integers(0, 2 ** 31 - 1),
       rate=st.floats(0.5, 40.0), hold=st.floats(1.0, 300.0), substeps=st.integers(1, 16))
def test_spec_toml_round_trip_property(n, seed, rate, hold, substeps):
    rng = np.random.default_rng(seed)
    base = toy_spec()
    text = TOY_SPEC.format(samples=n, D_low=130.0) + f"""
[[protocol]]
kind = "relaxation"
rate = {rate!r}
delta = 0.25
hold = {hold!r}

[solver]
viscous_substeps = {substeps}
"""
    s = specmod.parse(tomllib.loads(text))
    X = enrich.from_unit(base, rng.uniform(0, 1, (n, 3)))
    listed = enrich.enriched_spec(s, X)
    for spec in (s, listed):
        back = specmod.parse(tomllib.loads(specmod.dumps(spec)))
        assert back == spec and back.hash == spec.hash
    assert np.array_equal(np.stack([sampling.design(listed)[r.name] for r in s.vary], axis=1), X)


def test_unit_map_round_trips_and_matches_the_sobol_design():
    s = toy_spec()
    d = sampling.design(s)
    X = np.stack([d[r.name] for r in s.vary], axis=1)
    U = enrich.to_unit(s, X)
    assert np.allclose(U, sampling.unit_samples(s.samples, 3, "sobol", s.seed), atol=1e-12)
    assert np.allclose(enrich.from_unit(s, U), X, rtol=1e-12)


def test_select_is_greedy_by_score_keeps_its_distance_and_leaves_inputs_alone():
    rng = np.random.default_rng(0)
    U = rng.uniform(0, 1, (400, 3))
    score = rng.uniform(0, 1, 400)
    existing = rng.uniform(0, 1, (20, 3))
    U0, s0, e0 = U.copy(), score.copy(), existing.copy()
    plain = enrich.select(U, score, 10)
    assert plain.index.tolist() == np.argsort(-score)[:10].tolist() and plain.skipped_close == 0
    sel = enrich.select(U, score, 10, min_distance=0.25, existing=existing)
    P = U[sel.index]
    d = np.sqrt(((P[:, None] - P[None]) ** 2).sum(-1)) + np.eye(10)
    assert sel.index.size == 10 and d.min() >= 0.25
    assert np.sqrt(((P[:, None] - existing[None]) ** 2).sum(-1)).min() >= 0.25
    assert np.all(np.diff(sel.score) <= 0) and sel.skipped_close > 0
    # each pick is the best candidate not excluded by the earlier ones
    first = np.flatnonzero(np.sqrt(((U - existing[:, None]) ** 2).sum(-1)).min(0) >= 0.25)
    assert sel.index[0] == first[np.argmax(score[first])]
    assert np.array_equal(U, U0) and np.array_equal(score, s0) and np.array_equal(existing, e0)
    few = enrich.select(U, score, 50, min_distance=0.9)
    assert 1 <= few.index.size < 50
    for bad in (dict(k=0), dict(k=401), dict(k=3, min_distance=-1.0)):
        with pytest.raises(InputError):
            enrich.select(U, score, **bad)
    with pytest.raises(InputError, match="finite"):
        enrich.select(U, np.where(score > 0.5, np.nan, score), 3)


def test_thin_follows_the_weight_keeps_its_distance_and_leaves_inputs_alone():
    U = sampling.unit_samples(8192, 2, "sobol", 3)
    w = np.where(U[:, 0] < 0.5, 1.0, 0.25)          # 4 times the density on the left half
    U0, w0 = U.copy(), w.copy()
    sel = enrich.thin(U, w, 1000, seed=5)
    assert np.array_equal(U, U0) and np.array_equal(w, w0)
    assert sel.index.size == 1000 and np.array_equal(sel.score, w[sel.index])
    assert np.all(np.diff(sel.index) > 0)              # the candidates' own (space-filling) order
    left = np.mean(U[sel.index, 0] < 0.5)              # expected 0.8; binomial sd 0.013
    assert abs(left - 0.8) < 0.05
    assert np.array_equal(enrich.thin(U, w, 1000, seed=5).index, sel.index)      # seeded
    assert not np.array_equal(enrich.thin(U, w, 1000, seed=6).index, sel.index)
    # the first k of a longer thinning are the thinning of k
    assert np.array_equal(enrich.thin(U, w, 400, seed=5).index, sel.index[:400])
    existing = np.array([[0.25, 0.25]])
    far = enrich.thin(U, w, 30, min_distance=0.1, existing=existing, seed=5)
    P = U[far.index]
    d = np.sqrt(((P[:, None, :] - P[None, :, :]) ** 2).sum(-1)) + np.eye(len(P))
    assert d.min() >= 0.1 and np.all(np.sqrt(((P - existing) ** 2).sum(1)) >= 0.1)
    assert far.skipped_close > 0
    for bad, field in (({"weight": -w}, "weight"), ({"weight": 0 * w}, "weight"),
                       ({"weight": np.where(w > 0.5, np.nan, w)}, "weight"), ({"k": 0}, "samples"),
                       ({"min_distance": -1.0}, "min_distance")):
        kw = {"weight": w, "k": 10} | bad
        with pytest.raises(InputError, match=field):
            enrich.thin(U, kw.pop("weight"), kw.pop("k"), **kw)


class _OffsetModel:
    """A stand-in surrogate: the campaign's own curves plus a ZP volume offset that grows
    along the first input, so its error is known exactly."""

    def __init__(self, cs, slope):
        self.cs, self.slope, self.box, self.blocks = cs, slope, cs.box, tuple(cs.blocks)

    def error(self, X):                                   # V/V0, everywhere on the curve
        return 1e-3 * np.exp(self.slope * self.box.to_unit(X)[:, 0])

    def predict(self, X, spread=False, check=True, precision="float64"):
        rows = [int(np.flatnonzero(np.all(self.cs.X == x, axis=1))[0]) for x in X]
        return {k: v[rows] + (self.error(X)[:, None] if k[1] == "volume_zp" else 0.0)
                for k, v in self.cs.blocks.items()}


def test_error_model_learns_the_error_from_training_samples_only(toy_campaign):
    from scipy.stats import spearmanr

    from oomech.surrogate import acquisition

    cs = curves.from_campaign(store.open_campaign(toy_campaign))
    fake = _OffsetModel(cs, slope=1.5)
    em = acquisition.fit_error_model(fake, cs)
    tr = cs.where("train")
    assert em.errors.shape == (tr.n,) and np.allclose(em.errors, 100.0 * fake.error(tr.X))   # pp
    held = cs.subset(cs.split != "train")
    pred, true = em(held.X), 100.0 * fake.error(held.X)
    assert spearmanr(pred, true).statistic > 0.9
    assert np.max(np.abs(np.log(pred / true))) < 0.2                  # within 20 % on unseen samples
    with pytest.raises(InputError, match="quantity"):
        acquisition.fit_error_model(fake, cs, "pressure")
    with pytest.raises(InputError, match="campaign"):
        acquisition.fit_error_model(fake, cs.subset(np.arange(cs.n) < 4))


def test_enriched_spec_asks_the_same_question_with_training_samples_only():
    s = toy_spec()
    X = enrich.candidates(s, 5, seed=2)
    e = enrich.enriched_spec(s, X, name="toy-more")
    assert e.sampler == "listed" and e.samples == 5 and e.split == (1.0, 0.0, 0.0) and e.name == "toy-more"
    same = ("cases", "protocols", "vary", "fixed", "solver", "steps", "mesh", "output_rate", "min_points",
            "hold_points", "hold_first")
    assert all(getattr(e, k) == getattr(s, k) for k in same)
    assert set(sampling.split(e.samples, e.split, e.seed)) == {"train"}
    with pytest.raises(InputError, match="columns"):
        enrich.enriched_spec(s, X[:, :2])


def test_combine_appends_samples_and_refuses_another_question(toy_campaign, tmp_path):
    base = curves.from_campaign(store.open_campaign(toy_campaign))
    s = toy_spec()
    extra_nc = make_toy_campaign(tmp_path / "more", spec_text=specmod.dumps(enrich.enriched_spec(s, enrich.candidates(s, 6, 4))))
    extra = curves.from_campaign(store.open_campaign(extra_nc))
    both = curves.combine(base, extra)
    assert both.n == base.n + 6 and both.spec_hash == base.spec_hash
    assert np.sum(both.split == "train") == np.sum(base.split == "train") + 6
    assert np.array_equal(both.where("test").X, base.where("test").X)
    assert both.added == (("toy-enriched", extra.spec_hash, 6),)
    k = next(iter(base.blocks))
    assert np.array_equal(both.blocks[k][base.n:], extra.blocks[k]) and base.n == len(base.X)
    other = make_toy_campaign(tmp_path / "wide", samples=8, D_low=120.0)       # another box
    with pytest.raises(InputError, match="box"):
        curves.combine(base, curves.from_campaign(store.open_campaign(other)))
    import dataclasses
    fine = dataclasses.replace(extra, spec=extra.spec | {"mesh": "default"})
    with pytest.raises(InputError, match="mesh"):
        curves.combine(base, fine)
    older = dataclasses.replace(extra, fom_revision=base.fom_revision - 1)     # other solver defaults
    with pytest.raises(InputError, match="FOM revision"):
        curves.combine(base, older)
    t = next(iter(base.phase))
    for rel, ok in ((1e-14, True), (1e-6, False)):       # round-off of the D scaling, or another grid
        moved = dataclasses.replace(extra, phase=extra.phase | {t: extra.phase[t] * (1.0 + rel)})
        if ok:
            assert curves.combine(base, moved).n == base.n + 6
        else:
            with pytest.raises(InputError, match="grids"):
                curves.combine(base, moved)


def test_cli_enrich_then_train_on_both(toy_campaign, tmp_path, capsys):
    import json

    from oomech.cli import main
    from oomech.surrogate import acquisition, modelfile

    model = tmp_path / "s.npz"
    assert main(["surrogate", "train", str(toy_campaign), "--out", str(model), "--members", "3", "--hidden", "16,16",
                 "--epochs", "200", "--quiet"]) == 0
    sur = modelfile.load(model)
    base = specmod.load(toy_campaign.parent / "spec.toml")
    X = enrich.candidates(base, 256, 1)
    score = acquisition.spread_score(sur, X)
    assert score.shape == (256,) and np.all(score > 0)
    with pytest.raises(InputError):
        acquisition.spread_score(sur, X * np.array([10.0, 1.0, 1.0]))         # outside the box
    with pytest.raises(InputError, match="quantity"):
        acquisition.spread_score(sur, X, "pressure")
    out = tmp_path / "more.toml"
    capsys.readouterr()
    assert main(["dataset", "enrich", str(toy_campaign.parent / "spec.toml"), "--surrogate", str(model),
                 "--samples", "5", "--candidates", "256", "--min-distance", "0.1", "--out", str(out)]) == 0
    assert "picked 5 of 256 candidates" in capsys.readouterr().out
    new = specmod.load(out)
    U = enrich.to_unit(base, np.stack([sampling.design(new)[r.name] for r in base.vary], axis=1))
    assert np.all((U >= 0) & (U <= 1)) and new.split == (1.0, 0.0, 0.0)
    # the picks are the candidates of largest spread that keep the distance from the base samples
    have = sampling.design(base)
    E = enrich.to_unit(base, np.stack([have[r.name] for r in base.vary], axis=1))
    expect = enrich.select(enrich.to_unit(base, X), score, 5, 0.1, E)
    assert np.allclose(U, enrich.to_unit(base, X[expect.index]), atol=1e-12)
    # the error acquisition: a density following the error predicted from the training samples
    err = tmp_path / "err.toml"
    assert main(["dataset", "enrich", str(toy_campaign.parent / "spec.toml"), "--surrogate", str(model),
                 "--acquisition", "error", "--campaign", str(toy_campaign), "--power", "3",
                 "--samples", "4", "--candidates", "256", "--min-distance", "0.1", "--out", str(err)]) == 0
    assert "predicted volume_zp error" in capsys.readouterr().out and specmod.load(err).samples == 4
    em = acquisition.fit_error_model(sur, curves.from_campaign(store.open_campaign(toy_campaign)), seed=1)
    thin = enrich.thin(enrich.to_unit(base, X), em(X) ** 3, 4, 0.1, E, seed=1)
    U4 = enrich.to_unit(base, np.stack([sampling.design(specmod.load(err))[r.name] for r in base.vary], axis=1))
    assert np.allclose(U4, enrich.to_unit(base, X[thin.index]), atol=1e-12)
    for extra, field in ((["--acquisition", "error"], "--campaign"),
                         (["--acquisition", "error", "--campaign", str(toy_campaign), "--power", "0"], "--power")):
        assert main(["dataset", "enrich", str(toy_campaign.parent / "spec.toml"), "--surrogate", str(model),
                     "--samples", "2", "--out", str(tmp_path / "bad.toml")] + extra) == 2
        assert field in capsys.readouterr().err and not (tmp_path / "bad.toml").exists()
    more = make_toy_campaign(tmp_path / "more", spec_text=out.read_text())
    both = tmp_path / "both.npz"
    assert main(["surrogate", "train", str(toy_campaign), "--add-train", str(more), "--out", str(both),
                 "--members", "2", "--hidden", "16,16", "--epochs", "100", "--quiet",
                 "--metrics", str(tmp_path / "m.json")]) == 0
    m = json.loads((tmp_path / "m.json").read_text())
    assert m["n_train"] == sur.meta["n_train"] + 5 and m["n_test"] == sur.meta["n_test"]
    assert m["added_campaigns"][0]["samples"] == 5 and len(m["added_campaigns"][0]["campaign_sha"]) > 8
    # a campaign with held-out samples is not added, and a foreign box is refused
    assert main(["surrogate", "train", str(toy_campaign), "--add-train", str(toy_campaign), "--out",
                 str(tmp_path / "x.npz"), "--quiet"]) == 2
    assert not (tmp_path / "x.npz").exists()
    wide = tmp_path / "wide.toml"
    wide.write_text(TOY_SPEC.format(samples=8, D_low=120.0))
    assert main(["dataset", "enrich", str(wide), "--surrogate", str(model), "--samples", "2",
                 "--out", str(tmp_path / "w.toml")]) == 2
    assert not (tmp_path / "w.toml").exists()


REFERENCE = Path(__file__).resolve().parents[1] / "datasets" / "reference"


@pytest.mark.parametrize("name, base", [("gridded_enriched", "gridded"), ("gridded_error", "gridded_1024")])
def test_committed_enrichment_keeps_its_distance_and_asks_the_base_question(name, base):
    """The committed enrichment specs keep their picks at least 0.2 apart and 0.2 from
    every sample of the design they grew (unit cube of the sampling coordinates), and
    their committed campaigns are run on that design and combine with the base campaign."""
    from scipy.spatial.distance import cdist

    s, b = (specmod.load(REFERENCE / n / "spec.toml") for n in (name, base))
    X = np.column_stack([sampling.design(s)[r.name] for r in s.vary])
    Xb = np.column_stack([sampling.design(b)[r.name] for r in b.vary])
    U, Ub = enrich.to_unit(s, X), enrich.to_unit(s, Xb)
    d = cdist(U, U)
    np.fill_diagonal(d, np.inf)
    assert d.min() >= 0.2 - 1e-9 and cdist(U, Ub).min() >= 0.2 - 1e-9
    cs = curves.from_campaign(store.open_campaign(REFERENCE / name / "run" / "campaign.nc"))
    base_cs = curves.from_campaign(store.open_campaign(REFERENCE / "gridded" / "run" / "campaign.nc"))
    assert set(cs.split) == {"train"}
    np.testing.assert_allclose(cs.X, X[cs.sample], rtol=1e-12)
    both = curves.combine(base_cs, cs)
    assert both.n == base_cs.n + cs.n
