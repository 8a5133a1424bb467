"""Calibration on a toy surrogate: recovery within the reported uncertainty, identifiability,
Eq. 16, R^2, screening indices."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from conftest import TOY_TRUTH as TRUTH, toy_target
from oomech.calibration import objective, screening, uncertainty, workflow
from oomech.datasets import store
from oomech.errors import InputError
from oomech.surrogate import curves, network, train

@pytest.fixture(scope="module")
def sur(toy_campaign):
    cs = curves.from_campaign(store.open_campaign(toy_campaign))
    return train.train(cs, train.TrainOptions(config=network.TrainConfig(hidden=(64, 64), max_epochs=3000))).model


def test_eq16_and_r2():
    tg = toy_target(noise=0.0)
    ob = objective.Objective()
    pred = {"force": tg.force + 0.01 * tg.force.max(), "volume_zp": tg.volume_zp, "volume_op": tg.volume_op}
    # e_F = w/(n max F) sum (dF)^2 with w = 1/max F: (0.01)^2 exactly
    assert ob.value([tg], [pred]) == pytest.approx(1e-4, rel=1e-12)
    assert objective.r_squared(tg.force, tg.force) == 1.0
    assert objective.r_squared(tg.force, np.full_like(tg.force, tg.force.mean())) == pytest.approx(0.0, abs=1e-12)


def test_recovers_identifiable_parameters_within_their_uncertainty(sur):
    r = workflow.run(sur, [toy_target()], verify="none")
    for e in r.estimates:
        assert e.status == "identifiable"
        assert e.interval[0] <= TRUTH[e.name] <= e.interval[1], e
        assert e.sd_log < 0.05
    q = r.quality_surrogate["compression_relaxation"]
    assert q["r2_force"] > 0.99 and q["r2_volume_zp"] > 0.99
    assert r.seconds["total"] < 120


def test_a_parameter_the_data_cannot_see_is_reported_unidentifiable(sur):
    """The toy ZP volume does not depend on c0: fitted to volumes alone, c0 is free."""
    r = workflow.run(sur, [toy_target()], verify="none", objective=objective.Objective(quantities=("volume_zp",)))
    st = {e.name: e.status for e in r.estimates}
    assert st["c0"] == "not identifiable"
    assert st["k_ref"] != "not identifiable"


def test_lag1_effective_sample_size():
    rng = np.random.default_rng(0)
    e = rng.standard_normal(20000)
    ar = np.zeros_like(e)
    for i in range(1, e.size):
        ar[i] = 0.9 * ar[i - 1] + e[i]
    assert uncertainty.lag1(e) == pytest.approx(0.0, abs=0.02)
    assert uncertainty.lag1(ar) == pytest.approx(0.9, abs=0.02)


def test_data_outside_the_box_and_bad_free_parameters_are_refused(sur):
    with pytest.raises(InputError, match="D = 180"):
        workflow.run(sur, [toy_target(D=180.0)], verify="none")
    with pytest.raises(InputError, match="not an input"):
        workflow.run(sur, [toy_target()], free=("nu",), verify="none")


def test_sobol_screening_ranks_the_toy_dependencies(sur):
    ds = screening.screen(sur, "sobol", n=256, seed=1)
    ST = ds.ST
    assert float(ST.sel(observable="peak_force", parameter="c0")) > 0.5
    # the toy's ZP volume does not depend on c0 at all
    assert float(ST.sel(observable="volume_zp_ramp_end", parameter="c0")) < 0.05
    assert float(ST.sel(observable="xi", parameter="k_ref")) > 0.5
    assert all("units" in ds[v].attrs for v in ds.variables)
    m = screening.screen(sur, "morris", n=40, seed=1)
    mu = m.mu_star.sel(observable="peak_force")
    assert float(mu.sel(parameter="c0")) > float(mu.sel(parameter="k_ref"))
    assert "c0" in screening.influential(ds)


def write_measurement(path, tg, stacked=False):
    """A measurement file of one target (or, ``stacked``, of arrays already per specimen)."""
    import xarray as xr
    ex = (lambda a: np.atleast_1d(a)) if stacked else (lambda a: np.asarray(a)[None])
    ds = xr.Dataset({"force": (("specimen", "time"), ex(tg.force), {"units": "uN"}),
                     "volume_zp": (("specimen", "image"), ex(tg.volume_zp), {"units": "1"}),
                     "volume_op": (("specimen", "image"), ex(tg.volume_op), {"units": "1"}),
                     "image_time": (("specimen", "image"), ex(tg.image_time), {"units": "s"}),
                     "D": ("specimen", ex(tg.D), {"units": "um"}), "t_zp": ("specimen", ex(tg.t_zp), {"units": "um"})},
                    coords={"time": ("time", tg.time, {"units": "s"})},
                    attrs={"kind": "measurement", "case": tg.case, "protocol": tg.protocol})
    ds.to_netcdf(path)
    return path


def test_cli_calibrate_and_screen(sur, tmp_path, capsys):
    import json

    from oomech.cli import main
    from oomech.surrogate import modelfile
    m = modelfile.save(sur, tmp_path / "s.npz")
    data = write_measurement(tmp_path / "data.nc", toy_target())
    out = tmp_path / "cal"
    assert main(["calibrate", str(data), "--surrogate", str(m), "--verify", "none", "--out", str(out)]) == 0
    for f in ("parameters.toml", "calibration.nc", "verification.md", "verification.json", "fit.png"):
        assert (out / f).exists(), f
    import tomllib
    toml = tomllib.loads((out / "parameters.toml").read_text())
    assert toml["parameters"]["c0"] == pytest.approx(TRUTH["c0"], rel=0.01)
    assert toml["uncertainty"]["c0"]["status"] == "identifiable"
    assert json.loads((out / "verification.json").read_text())["rows"][0]["surrogate.r2_force"] > 0.99
    assert main(["screen", str(m), "--method", "morris", "--n", "20", "--out", str(tmp_path / "scr")]) == 0
    assert (tmp_path / "scr" / "screening_morris.png").exists()
    # bad input: exit 2, nothing written
    assert main(["calibrate", str(data), "--surrogate", str(m), "--free", "c0,D", "--out", str(tmp_path / "bad")]) == 2
    assert not (tmp_path / "bad").exists()
    assert main(["calibrate", str(tmp_path / "none.nc"), "--surrogate", str(m), "--out", str(tmp_path / "bad")]) == 2
    # --per-specimen: two specimens of one file (own D, own c0; time grid padded with NaN)
    a = toy_target(D=136.0, seed=4, truth={"c0": 2.0e4, "k_ref": 5e-13})
    b = toy_target(D=146.0, seed=5, truth={"c0": 2.6e4, "k_ref": 5e-13})
    n = max(a.time.size, b.time.size)
    t = a.time if a.time.size == n else b.time
    pad = [np.concatenate([x.force, np.full(n - x.force.size, np.nan)]) for x in (a, b)]
    two = dataclasses.replace(a, time=t, force=np.vstack(pad), volume_zp=np.vstack([a.volume_zp, b.volume_zp]),
                              volume_op=np.vstack([a.volume_op, b.volume_op]),
                              image_time=np.vstack([a.image_time, b.image_time]), D=np.array([a.D, b.D]),
                              t_zp=np.array([a.t_zp, b.t_zp]))
    data2 = write_measurement(tmp_path / "two.nc", two, stacked=True)
    out2 = tmp_path / "pop"
    assert main(["calibrate", str(data2), "--surrogate", str(m), "--verify", "none", "--per-specimen",
                 "--out", str(out2)]) == 0
    pop = json.loads((out2 / "population.json").read_text())
    assert pop["n_specimens"] == 2 and (out2 / "specimen_01" / "parameters.toml").exists()
    assert [sp["values"]["c0"] for sp in pop["specimens"]] == pytest.approx([2.0e4, 2.6e4], rel=0.01)
    assert "between-specimen sd" in capsys.readouterr().out
    assert main(["calibrate", str(data2), str(data), "--surrogate", str(m), "--per-specimen",
                 "--out", str(tmp_path / "bad")]) == 2


def test_a_laplace_interval_covering_the_box_overrules_a_sharp_profile():
    """With the FOM's curvature, identifiable needs both the (surrogate's) profile and the
    curvature: a Laplace interval that reaches both box ends gives 'not identifiable', one
    end 'bounded on one side'; without it the profile decides."""
    from oomech.calibration import models

    box = curves.InputBox(("a", "b", "c"), np.array([1.0, 0.0, 1.0]), np.array([4.0, 1.0, 4.0]),
                          np.array([True, False, True]))
    space = models.ParameterSpace(box, ("a", "b", "c"), {})
    lap = uncertainty.Laplace(None, np.array([0.01, 2.0, 0.3]), None, 1.0, 10.0, (), None, None)
    prof = [uncertainty.Profile(n, np.zeros(1), np.zeros(1), (-0.5, 0.5), "identifiable") for n in "abc"]
    u = np.array([0.0, 0.0, 0.8])
    alone = workflow.estimates(space, u, lap, np.zeros((3, 3)), prof)
    assert all(e.status == "identifiable" for e in alone)
    est = {e.name: e for e in workflow.estimates(space, u, lap, np.zeros((3, 3)), prof, fom_curvature=True)}
    assert est["a"].status == "identifiable"
    assert est["b"].status == "not identifiable" and est["b"].interval == (0.0, 1.0)
    assert est["c"].status == "bounded on one side" and est["c"].interval[1] == pytest.approx(4.0)
    # sd in physical units: 0.3 * ln(4) / 2 in ln c; the lower end stays inside the box
    sd_c = 0.3 * np.log(4.0) / 2
    assert est["c"].sd_log == pytest.approx(sd_c)
    assert est["c"].interval[0] == pytest.approx(est["c"].value * np.exp(-1.96 * sd_c))


def test_the_truth_space_holds_the_truth_and_maps_back_to_it():
    """Validation at the truth of synthetic data: free parameters at their true values,
    held ones replaced where the truth names them, inputs untouched; a free parameter
    without a true value is refused by name."""
    from oomech.calibration import models, validation

    box = curves.InputBox(("a", "b", "c", "D"), np.array([1.0, 0.0, 1.0, 100.0]),
                          np.array([4.0, 1.0, 4.0, 200.0]), np.array([True, False, True, False]))
    space = models.ParameterSpace(box, ("a", "b"), {"c": 2.0})
    held0 = dict(space.held)
    ts, u = validation.truth_space(space, {"a": 3.0, "b": 0.25, "c": 1.5, "z": 9.0})
    X = ts.rows(u[None, :], {"D": 150.0})[0]
    assert X == pytest.approx([3.0, 0.25, 1.5, 150.0], rel=1e-12)
    assert ts.free == space.free and space.held == held0
    with pytest.raises(InputError, match="free parameter.*b"):
        validation.truth_space(space, {"a": 3.0})


REF_SUR = Path(__file__).resolve().parent.parent / "datasets" / "reference" / "surrogate.npz"


def _scatter_free(m, truth, protocols, seed=3, D=142.71, t_zp=14.43):
    """Compression curves of surrogate ``m`` at ``truth`` (one target per protocol, at one
    geometry, 10 Hz force with 0.2 uN noise, ZP images at synth's times with 0.001 noise)
    and the parameter space freeing every truth key."""
    from oomech.calibration import models, targets
    from oomech.datasets import synth
    from oomech.fom import protocol

    space = models.ParameterSpace(m.box, tuple(truth), workflow.default_held(m, tuple(truth)))
    rng = np.random.default_rng(seed)
    out = []
    for name in protocols:
        prot = protocol.named(name, D)
        t = np.arange(0.0, prot.duration, 0.1)
        ti = synth.image_times(prot, D)
        b = targets.Target("compression", name, t, np.zeros_like(t), ti, np.ones_like(ti), np.ones_like(ti), D, t_zp)
        p = models.SurrogateModel(m, [b], space).predict(space.unit_of(truth)[None, :])[0]
        out.append(dataclasses.replace(b, force=p["force"][0] + rng.normal(0, 0.2, t.size),
                                       volume_zp=p["volume_zp"][0] + rng.normal(0, 0.001, ti.size),
                                       volume_op=p["volume_op"][0]))
    return out


@pytest.mark.slow
@pytest.mark.skipif(not REF_SUR.exists(), reason="the reference surrogate is not committed")
def test_compression_relaxation_identifies_the_parameters_without_specimen_scatter():
    """The main job's fit to the mean curves of scattered virtual oocytes ends with k_ref
    at its box end, its intervals missing the truth. Without the specimen scatter (curves
    of the committed surrogate at the truth and the mean geometry, 0.2 uN sensor noise at
    10 Hz, 0.001 on six ZP images) the same calibration calls all six identifiable and
    recovers c0, c_f, c_fd and k_ref inside their 95 % intervals: the data identify k_ref,
    and the main job's bias is that of a mean curve of scattered specimens. nu and beta
    both set the fibres' relaxation rate: their correlation is reported (-1.00 here), the
    estimate can slide along that ridge beyond the linear interval, and the profile
    interval covers the truth."""
    from oomech import pipeline
    from oomech.surrogate import modelfile

    m = modelfile.load(REF_SUR)
    truth = pipeline.TRUTH
    tg = _scatter_free(m, truth, ["relaxation"])[0]
    r = workflow.run(m, [tg], verify="none")
    est = {e.name: e for e in r.estimates}
    assert set(est) == set(truth)
    assert all(e.status == "identifiable" for e in r.estimates), r.estimates
    for n in ("c0", "c_f", "c_fd", "k_ref"):
        assert est[n].interval[0] <= truth[n] <= est[n].interval[1], est[n]
    assert est["c0"].sd_log < 0.02 and est["k_ref"].sd_log < 0.1
    pairs = {(q["a"], q["b"]): q["r"] for q in uncertainty.correlated_pairs(r.laplace.correlation, list(r.space.free))}
    assert pairs.get(("nu", "beta"), 0.0) < -0.95, pairs
    assert est["nu"].sd_log > 0.07 and est["beta"].sd_log > 10.5     # the ridge: see the cyclic test
    for n in ("nu", "beta"):
        assert est[n].profile_interval[0] <= truth[n] <= est[n].profile_interval[1], est[n]


@pytest.mark.slow
@pytest.mark.skipif(not REF_SUR.exists(), reason="the reference surrogate is not committed")
def test_a_cyclic_protocol_beside_the_relaxation_separates_nu_and_beta():
    """The same scatter-free data (noise seed 3) plus compression cyclic curves: fitted
    together, nu and beta are pinned twice as tightly as by relaxation alone (measured
    sd(ln nu) 0.047 against 0.108, sd(beta) 7.9 against 15.5) and land inside their
    intervals (relaxation alone: nu 2.5 sd off along the ridge, beta at the box end)."""
    from oomech import pipeline
    from oomech.surrogate import modelfile

    m = modelfile.load(REF_SUR)
    truth = pipeline.TRUTH
    r = workflow.run(m, _scatter_free(m, truth, ["relaxation", "cyclic"]), verify="none")
    est = {e.name: e for e in r.estimates}
    for n in truth:
        assert est[n].status == "identifiable" and est[n].interval[0] <= truth[n] <= est[n].interval[1], est[n]
    assert est["nu"].sd_log < 0.07 and est["beta"].sd_log < 10.5, (est["nu"], est["beta"])


def test_correlated_pairs_are_named_strongest_first():
    C = np.array([[1.0, 0.2, -0.97, np.nan], [0.2, 1.0, 0.5, 0.99], [-0.97, 0.5, 1.0, 0.0], [np.nan, 0.99, 0.0, 1.0]])
    assert uncertainty.correlated_pairs(C, list("abcd")) == [{"a": "b", "b": "d", "r": 0.99},
                                                             {"a": "a", "b": "c", "r": -0.97}]
    assert uncertainty.correlated_pairs(C, list("abcd"), threshold=0.999) == []
    with pytest.raises(ValueError, match="expected 3 x 3"):
        uncertainty.correlated_pairs(C, list("abc"))


def test_per_specimen_calibration_recovers_each_specimen_and_the_population(sur):
    """Six toy specimens scattered around the truth (ln c0 sd 0.15, ln k_ref sd 0.25 drawn,
    D from 132 to 148 um): each, calibrated at its own geometry, recovers its own
    parameters to the toy surrogate's accuracy (measured: c0 within 0.4 %, k_ref within
    2.3 %; the sensor noise alone would allow 0.1 % and 1 %); the pooled centre matches the
    specimens' mean, and the between-specimen sd comes out at the drawn one (1 % and 3 %
    off; the estimation variance removed)."""
    from oomech.calibration import population

    rng = np.random.default_rng(11)
    n = 6
    drawn = [{"c0": TRUTH["c0"] * np.exp(0.15 * z1), "k_ref": TRUTH["k_ref"] * np.exp(0.25 * z2)}
             for z1, z2 in rng.standard_normal((n, 2))]
    tgs = [toy_target(D=D, seed=20 + k, truth=tr) for k, (D, tr) in enumerate(zip(np.linspace(132, 148, n), drawn))]
    pop = population.calibrate_specimens(sur, tgs, verify="none", profile_points=3)
    assert pop.skipped == ()
    for r, tr in zip(pop.specimens, drawn):
        for e in r.estimates:
            assert abs(np.log(e.value / tr[e.name])) < 0.03, (e, tr)
    for e in pop.estimates:
        x = np.log([tr[e.name] for tr in drawn])
        assert e.log_scale and e.n_identifiable == n
        assert abs(np.log(e.centre) - x.mean()) < 0.01, (e, x.mean())
        assert abs(e.sd_between / x.std(ddof=1) - 1) < 0.1, (e, x.std(ddof=1))
        lo, hi = e.interval95
        assert lo < np.exp(x.mean()) < hi
    tab = population.table(pop)
    assert tab["n_specimens"] == n and len(tab["specimens"]) == n
    with pytest.raises(InputError, match="at least 2"):
        population.calibrate_specimens(sur, tgs[:1], verify="none")
    # a specimen outside the surrogate's box is skipped with its reason, not fatal
    out = dataclasses.replace(tgs[0], D=400.0)
    pop2 = population.calibrate_specimens(sur, [out] + tgs[1:3], verify="none", profile_points=3)
    assert [k for k, _ in pop2.skipped] == [0] and "D = 400" in pop2.skipped[0][1]
    assert pop2.indices == (1, 2) and [sp["index"] for sp in population.table(pop2)["specimens"]] == [1, 2]


def test_a_measurement_file_splits_into_its_specimens():
    """targets.specimens: one target per specimen at its own geometry and image times; a
    specimen without force samples is left out; a file without per-specimen curves is
    refused by name."""
    import xarray as xr

    from oomech.calibration import targets

    t = np.arange(0.0, 5.0, 0.5)
    F = np.vstack([np.sin(t), 2 * np.sin(t), np.full_like(t, np.nan)])
    ds = xr.Dataset({"force": (("specimen", "time"), F), "volume_zp": (("specimen", "image"), np.ones((3, 2))),
                     "image_time": (("specimen", "image"), np.array([[0, 1.0], [0, 1.5], [0, 2.0]])),
                     "D": ("specimen", [140.0, 145.0, 150.0]), "t_zp": ("specimen", [14.0, 15.0, 16.0])},
                    coords={"time": t}, attrs={"case": "compression", "protocol": "relaxation"})
    tg = targets.specimens(ds)
    assert [x.D for x in tg] == [140.0, 145.0] and tg[1].t_zp == 15.0
    assert np.array_equal(tg[1].force, 2 * np.sin(t)) and np.array_equal(tg[1].image_time, [0.0, 1.5])
    assert tg[0].pixel_um is None and np.isnan(tg[0].volume_op).all()
    with pytest.raises(InputError, match="specimen"):
        targets.specimens(ds.isel(specimen=0))


def test_the_calibration_differences_the_surrogate_in_float64(sur):
    """Least squares takes finite differences of the surrogate (steps of 1e-4 in unit
    coordinates); its model evaluates small batches in float64, so a central difference
    stays smooth down to steps of 1e-6, where float32 round-off (1e-7 of the outputs)
    would be a tenth of the difference."""
    from oomech.calibration import models

    names = tuple(TRUTH)
    space = models.ParameterSpace(sur.box, names, workflow.default_held(sur, names))
    sm = models.SurrogateModel(sur, [toy_target()], space)
    u = space.unit_of(TRUTH)

    def force(v):
        return sm.predict(v[None, :])[0]["force"][0]
    for j in range(u.size):
        e = np.zeros_like(u)
        e[j] = 1.0
        d = {h: (force(u + h * e) - force(u - h * e)) / (2 * h) for h in (1e-4, 1e-6)}
        scale = float(np.abs(d[1e-4]).max())
        assert scale > 0.0
        np.testing.assert_allclose(d[1e-6], d[1e-4], rtol=0, atol=1e-5 * scale)


def test_route_takes_the_surrogate_only_where_it_covers_the_data(sur, tmp_path):
    """calibration.route.choose: the toy surrogate (compression relaxation and cycle, D in
    [130, 150] um, t_zp fixed) covers the toy target; another protocol, a diameter outside
    its box or a thickness it was not trained at send the data to the FOM, saying why."""
    import dataclasses

    from oomech.calibration import route
    t = toy_target()
    assert route.choose(sur, [t]).name == "surrogate"
    assert route.choose(None, [t]) == route.Route("fom", "no surrogate given")
    ramp = tmp_path / "lab_ramp.txt"
    ramp.write_text("0 0\n25 0.5\n145 0.5\n")
    cases = {"not compression_lab_ramp": dataclasses.replace(t, protocol=str(ramp)),
             "outside its box": dataclasses.replace(t, D=160.0),
             "trained at t_zp": dataclasses.replace(t, t_zp=16.0),
             "not indentation_relaxation": dataclasses.replace(t, case="indentation")}
    for why, target in cases.items():
        r = route.choose(sur, [t, target])
        assert r.name == "fom" and why in r.reason, (why, r.reason)


def test_a_protocol_the_fom_cannot_run_is_refused_before_any_run(tmp_path):
    import dataclasses

    from oomech.calibration import route
    t = toy_target()
    route.check_fom_runnable([t])
    deep = tmp_path / "deep.txt"
    deep.write_text("0 0\n20 0.9\n")
    with pytest.raises(InputError, match=r"protocol.delta: reaches 0.9; the FOM is run to delta <= 0.8"):
        route.check_fom_runnable([dataclasses.replace(t, protocol=str(deep))])
    with pytest.raises(InputError, match="protocol: file not found"):
        route.check_fom_runnable([dataclasses.replace(t, protocol=str(tmp_path / "missing.txt"))])
