"""Discrepancy workflow: the naming rule and its evidence on linear problems, and blind tests on FOM data
with a hidden effect (short protocols, coarse mesh, one virtual oocyte per protocol)."""
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from oomech.discrepancy import localise, naming
from oomech.fom.solver_table import FAST

N_LIN, SIGMA = 600, 1e-3


def _linear_problem(seed=0):
    """Three protocols of 200 rows, two baseline directions, white noise SIGMA."""
    rng = np.random.default_rng(seed)
    prot = np.repeat(np.array(["a", "b", "c"]), N_LIN // 3)
    t = np.linspace(0, 1, N_LIN // 3)
    J = np.column_stack([np.tile(t, 3), np.tile(t ** 2, 3)])
    r = SIGMA * rng.standard_normal(N_LIN) + J @ np.array([0.01, -0.02])
    return t, prot, J, r


def _signatures(t):
    return {"one": np.tile(np.sin(6 * t), 3) * np.repeat([1.0, 0.5, 2.0], N_LIN // 3),
            "two": np.tile(np.exp(-5 * t), 3) * np.repeat([0.2, 1.0, 1.5], N_LIN // 3)}


def _decide(r, J, prot, S: dict, bounds=(0.0, 3.0), families=None, **kw):
    """naming.decide on the linear problem: S {name: signature}, families {name: nodes}."""
    base = naming.fit("baseline", r, J, None, prot)
    fits = [naming.fit(k, r, J, v, prot, bounds) for k, v in S.items()]
    fits += [naming.fit_family(k, r, J, nodes, prot, bounds) for k, nodes in (families or {}).items()]
    blocks = [N_LIN // 3] * 3
    b, scores, _ = naming.weigh(base, fits, blocks, np.full(N_LIN, SIGMA ** 2))
    return naming.decide(b, scores, naming.whiteness(base.residual, blocks), **kw)


def _linear_case(kind, seed=0, bounds=(0.0, 3.0)):
    t, prot, J, r = _linear_problem(seed)
    S = _signatures(t)
    if kind == "one":
        r = r + 0.8 * S["one"]
    if kind == "other":
        r = r + 0.5 * np.tile(np.cos(17 * t), 3) * np.repeat([1.0, -1.0, 0.3], N_LIN // 3)
    return _decide(r, J, prot, S, bounds)


def test_naming_rule_on_linear_problems():
    d = _linear_case("one")
    assert d.answer == "one" and d.scores[0].strength == pytest.approx(0.8, rel=0.02)
    assert d.evidence["candidates"][0]["significant"] and d.scores[0].p < 1e-10
    assert _linear_case("none").answer == "none needed"
    other = _linear_case("other")
    assert other.answer == "unexplained", other.reason


def test_a_candidate_pinned_at_its_bound_is_not_named():
    """The hidden effect at strength 0.8 but an admissible range [0, 0.5]: its signature
    still fits best, at the bound, which is no explanation by an effect of that range."""
    d = _linear_case("one", bounds=(0.0, 0.5))
    assert d.scores[0].name == "one" and d.scores[0].at_bound
    assert d.scores[0].strength == pytest.approx(0.5)
    assert d.answer == "unexplained" and "pinned" in d.reason


def test_a_weak_effect_inside_twice_the_noise_is_named_on_evidence():
    """The effect's RMS is a third of the noise (data RMS 1.05x the noise, which an
    RMS-to-noise gate of 2 calls adequate), but over 600 rows the likelihood ratio is
    decisive: the candidate is named, with its p-value far below alpha."""
    t, prot, J, r = _linear_problem(1)
    S = {k: SIGMA * v for k, v in _signatures(t).items()}      # strengths of order 1
    eff = 0.3 * SIGMA / np.sqrt(np.mean(S["one"] ** 2)) * S["one"]
    assert np.sqrt(np.mean(eff ** 2)) == pytest.approx(0.3 * SIGMA)
    d = _decide(r + eff, J, prot, S)
    assert d.answer == "one", d.reason
    assert d.scores[0].p < 1e-4


def test_false_alarms_on_white_noise_stay_near_the_stated_rate():
    """200 noise-only problems with two plain candidates and one family (shape fitted over
    five nodes, a grid of 65 shapes): at alpha = 0.05 no more than 6 % claim an effect
    (binomial 95 % upper bound on 200 draws at a true 5 %: 8 %), and the baseline's
    whiteness test sends at most 8 % to "unexplained"."""
    claimed = unexplained = 0
    for seed in range(200):
        t, prot, J, r = _linear_problem(100 + seed)
        fam = {"fam": [(np.log(tau), np.tile(np.exp(-t / tau), 3)) for tau in (0.05, 0.1, 0.2, 0.4, 0.8)]}
        d = _decide(r, J, prot, _signatures(t), families=fam, alpha=0.05)
        claimed += d.answer not in ("none needed", "unexplained")
        unexplained += d.answer == "unexplained"
    assert claimed <= 12 and unexplained <= 16, (claimed, unexplained)


def test_the_predicted_detection_limit_is_where_the_likelihood_ratio_test_flags_nine_in_ten():
    """naming.detectable on the linear problem (signature "one", level 0.01 / 2, one degree of
    freedom; the noise's stand-in a white draw of exactly SIGMA's RMS): the limit is at or just
    above the strength the white-noise power puts at 0.9 (up to 0.95: the AR(1) weights of a
    white residual are a little below 1, which makes it conservative), and over 400 noise
    draws at 0.6 and 1 x the limit the share the test flags matches that power to 0.06
    (binomial sd at most 0.025). A signature inside the baseline's span is never detectable."""
    from scipy import stats
    t, prot, J, _ = _linear_problem(7)
    S = _signatures(t)["one"]
    blocks, level = [N_LIN // 3] * 3, 0.01 / 2
    stand_in = np.random.default_rng(3).standard_normal(N_LIN)
    stand_in *= SIGMA / np.sqrt(np.mean(stand_in ** 2))
    a_star = naming.detectable(J, S, stand_in, blocks, 1, level)
    crit = stats.chi2.isf(level, 1)
    S_perp = S - J @ np.linalg.lstsq(J, S, rcond=None)[0]

    def power(a):               # the unweighted statistic's, white noise of variance SIGMA^2
        return stats.ncx2.sf(crit, 1, a ** 2 * np.sum(S_perp ** 2) / SIGMA ** 2)
    assert 0.9 <= power(a_star) <= 0.95
    for factor in (0.6, 1.0):
        a = factor * a_star
        flagged = 0
        for seed in range(400):
            _, _, _, r = _linear_problem(1000 + seed)
            r = r + a * S
            base = naming.fit("baseline", r, J, None, prot)
            b, (sc,), _ = naming.weigh(base, [naming.fit("one", r, J, S, prot)], blocks, np.full(N_LIN, SIGMA ** 2))
            flagged += sc.p < level
        assert abs(flagged / 400 - power(a)) <= 0.06, (factor, flagged / 400, power(a))
    assert naming.detectable(J, J @ np.array([1.0, 2.0]), stand_in, blocks, 1, level) == np.inf


def test_what_the_data_can_detect_is_given_at_the_nodes_or_at_shapes_between_them():
    """workflow.detection on a one-family library over the linear problem: a row per node;
    at a node's own shape the interpolated signature gives the node's limit, and halfway
    (in log shape) between signatures S and 2 S it gives the limit of 1.5 S (2/3 of S's:
    the limit scales inversely with the signature)."""
    from oomech.discrepancy import candidates, workflow
    t, prot, J, r = _linear_problem(4)
    S = _signatures(t)["one"]
    fam = candidates.Candidate("fam", "op_visc_modulus", 300.0, shape=candidates.Shape("op_visc_time", 1.0, 4.0, 2))
    settings = workflow.Settings(library=(fam,), nuisances=())
    lin = workflow.Linearisation({}, [], J, (((0.0, S), (np.log(4.0), 2.0 * S)),))
    base = naming.fit("baseline", r, J, None, prot)
    fitted = (base, [naming.fit_family("fam", r, J, list(lin.nodes[0]), prot)], ([N_LIN // 3] * 3, None, None))
    rows = workflow.detection(lin, fitted, settings)
    assert [row["shape"] for row in rows] == pytest.approx([1.0, 4.0])
    a1, a4 = (row["strength"] for row in rows)
    assert a4 == pytest.approx(a1 / 2, rel=1e-9)
    at = workflow.detection(lin, fitted, settings, shapes={"fam": [1.0, 2.0]})
    assert at[0]["strength"] == pytest.approx(a1, rel=1e-9)
    assert at[1]["strength"] == pytest.approx(a1 / 1.5, rel=1e-9) and at[1]["shape"] == pytest.approx(2.0)


def test_a_family_recovers_its_shape_and_pays_for_it():
    """The hidden effect exp(-t / 0.3) at strength 0.05, a family over tau in [0.05, 0.8]
    (9 log-spaced nodes, piecewise-linear between them): the fitted tau is within 10 % of
    0.3 and the strength within 5 %; the family is charged one parameter more than a plain
    candidate at the right shape (IC + log N_eff, same fit)."""
    t, prot, J, r = _linear_problem(2)
    true = np.tile(np.exp(-t / 0.3), 3) * np.repeat([1.0, 0.6, 1.4], N_LIN // 3)
    r = r + 0.05 * true
    nodes = [(np.log(tau), np.tile(np.exp(-t / tau), 3) * np.repeat([1.0, 0.6, 1.4], N_LIN // 3))
             for tau in np.geomspace(0.05, 0.8, 9)]
    fam = naming.fit_family("fam", r, J, nodes, prot)
    assert np.exp(fam.shape) == pytest.approx(0.3, rel=0.1)
    assert fam.strength == pytest.approx(0.05, rel=0.05) and fam.n_extra == 2
    exact = naming.fit("exact", r, J, true, prot)
    base = naming.fit("baseline", r, J, None, prot)
    b, (sf, se), w = naming.weigh(base, [dataclasses.replace(exact, name="as family", n_extra=2), exact],
                                  [N_LIN // 3] * 3)
    assert sf.ic - se.ic == pytest.approx(np.log(w["n_eff"]))


def test_two_candidates_alike_are_ambiguous():
    """Two signatures that differ by 0.01 % of their size explain the data equally well:
    the answer names both, and the evidence lists both as admissible."""
    t, prot, J, r = _linear_problem(3)
    one = _signatures(t)["one"]
    twin = one * (1 + 1e-4 * np.tile(t, 3))
    d = _decide(r + 0.5 * one, J, prot, {"one": one, "twin": twin})
    assert d.answer in ("ambiguous: one or twin", "ambiguous: twin or one"), d.reason
    assert set(d.named) == {"one", "twin"}
    assert sum(c["admissible"] for c in d.evidence["candidates"]) == 2


def test_phases_of_the_protocols():
    from oomech.fom import protocol
    assert [p[0] for p in localise.phases(protocol.relaxation(140.0))] == ["ramp", "hold"]
    assert [p[0] for p in localise.phases(protocol.cyclic(140.0))] == ["loading", "unloading"]


@pytest.fixture(scope="module")
def short_protocols(tmp_path_factory):
    d = tmp_path_factory.mktemp("prot")
    (d / "relax.txt").write_text("0 0\n3 0.4\n9 0.4\n")
    (d / "cycle.txt").write_text("0 0\n4 0.4\n8 0\n")
    return [("compression", str(d / "relax.txt")), ("compression", str(d / "cycle.txt")),
            ("indentation", str(d / "relax.txt"))]


#: the FOM of the blind cases, data and workflow alike: the fast integration, as the cases
#: check the naming on the FOM's own discrete answer (CI's cost: short protocols, coarse mesh)
BLIND_SOLVER = tuple(sorted(FAST.items()))


def blind_data(plan, hidden, seed=10):
    from oomech.calibration import targets as T
    from oomech.datasets import synth
    from oomech.fom.parameters import Parameters
    truth = Parameters({"c0": 2.0e4, "k_ref": 8e-13})
    out = []
    for i, (case, prot) in enumerate(plan):
        spec = synth.SynthSpec(n_specimens=1, case=case, protocol=prot, mesh="coarse", seed=seed + i, scatter=(),
                               D_sd=0.0, t_zp_sd=0.0, force_noise_uN=0.05, solver=BLIND_SOLVER)
        meas, _ = synth.generate(spec, truth=truth, extra_effect=(lambda p: p.replace(**hidden)) if hidden else None)
        out.append(T.from_measurement(meas))
    return out


def drawn_benchmark():
    """benchmarks/discrepancy_drawn.py (a script, loaded by path)."""
    import importlib.util
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "discrepancy_drawn.py"
    spec = importlib.util.spec_from_file_location("discrepancy_drawn", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def drawn_case(case_id):
    bench = drawn_benchmark()
    (case,) = [c for c in bench.draw() if c["id"] == case_id]
    return bench, case


# CI's share of the drawn blind benchmark (benchmarks/discrepancy_drawn.py): one drawn
# effect and one control, data and workflow on the extra-coarse mesh (the naming is tested
# on the FOM's own discrete answer, so on any mesh; the benchmark runs on the coarse one);
# one class each, so that pytest-xdist's --dist=loadscope runs them on two workers.
@pytest.mark.slow
class TestDrawnControl:
    def test_a_drawn_control_is_answered_none_needed(self):
        bench, case = drawn_case("control-0")
        row = bench.run_case(case, workers=1, mesh="xcoarse")
        assert row["answer"] == "none needed", row["reason"]
        assert row["baseline"]["c0"] == pytest.approx(2.0e4, rel=0.03)
        assert all(c["p"] >= row["evidence"]["level_per_candidate"] for c in row["evidence"]["candidates"])


@pytest.mark.slow
class TestDrawnEffect:
    def test_a_slow_ooplasm_relaxation_is_named_with_its_time_and_the_gap_shrinks(self):
        """The drawn case of a Maxwell branch at 0.59x the reference modulus and 22 s,
        4.4x the reference's 5 s (the form the damage candidate absorbed before the
        candidates became families): named, its fitted time within a factor 2 of 22 s, and
        the held-out force gap at least halved."""
        bench, case = drawn_case("ooplasm viscoelasticity-2")
        assert case["hidden"]["op_visc_time"] == pytest.approx(22.0, rel=0.01)
        row = bench.run_case(case, workers=1, mesh="xcoarse")
        assert row["answer"] == "ooplasm viscoelasticity", row["reason"]
        (alt,) = row["alternatives"]
        assert 11.0 < alt["shape"] < 44.0
        assert row["gap_shrink"] >= 0.5, row
        # what the data can detect: a row per candidate and shape node, and the effect found
        # is above its predicted limit at every node
        from oomech.discrepancy import candidates
        det = row["detection"]
        assert {d["name"] for d in det} == {c.name for c in candidates.LIBRARY + candidates.NUISANCES}
        visc = [d for d in det if d["name"] == "ooplasm viscoelasticity"]
        assert len(visc) == 3 and all(0 < d["strength"] < case["strength"] for d in visc), visc


def test_fom_volumes_are_measured_like_the_image_data(short_protocols):
    """At the truth, without noise on the volumes, the workflow's FOM run measures the
    same image volumes as the synthetic experiment (same pixels, same cubature); the exact
    FE volumes differ from them by the imaging error."""
    from oomech.discrepancy import workflow
    t = blind_data(short_protocols[:1], {})[0]
    assert t.pixel_um is not None
    truth = {"c0": 2.0e4, "k_ref": 8e-13}
    imaged = workflow.fom_run(t, truth, "coarse", imaging=True, solver=BLIND_SOLVER)["volume_zp"]
    exact = workflow.fom_run(t, truth, "coarse", imaging=False, solver=BLIND_SOLVER)["volume_zp"]
    np.testing.assert_allclose(imaged, t.volume_zp, rtol=0, atol=1e-12)
    assert np.max(np.abs(exact - t.volume_zp)) > 1e-5


def test_a_geometry_scale_runs_the_fom_on_the_scaled_stated_geometry(short_protocols):
    """t_zp_scale and D_scale (candidates.GEOMETRY_SCALES) are nuisance factors on the stated
    geometry: a run with them is the run of the target with its D and t_zp scaled; absent,
    they are 1."""
    import dataclasses

    from oomech.discrepancy import candidates, workflow
    t = blind_data(short_protocols[:1], {})[0]
    truth = {"c0": 2.0e4, "k_ref": 8e-13}
    scaled = workflow.fom_run(t, truth | {"t_zp_scale": 1.1, "D_scale": 0.97}, "xcoarse", imaging=False,
                              solver=BLIND_SOLVER)
    moved = workflow.fom_run(dataclasses.replace(t, D=0.97 * t.D, t_zp=1.1 * t.t_zp), truth, "xcoarse",
                             imaging=False, solver=BLIND_SOLVER)
    plain = workflow.fom_run(t, truth, "xcoarse", imaging=False, solver=BLIND_SOLVER)
    np.testing.assert_array_equal(scaled["force"], moved["force"])
    assert np.max(np.abs(scaled["force"] - plain["force"])) > 0.01 * np.max(plain["force"])
    assert candidates.value_of(truth, "t_zp_scale") == 1.0 and candidates.value_of(truth, "c0") == 2.0e4


def test_anisotropy_candidate_keeps_the_through_thickness_conductivity():
    """Switched on, the candidate raises the in-plane conductivity (the FOM's k_ref) by
    1 / k_ratio and leaves the through-thickness one (k_ref k_ratio) at the baseline's;
    at strength 0 it is the baseline."""
    from oomech.discrepancy import candidates
    c = candidates.by_name("anisotropic permeability")
    base = {"c0": 2.0e4, "k_ref": 8e-13}
    on = c.apply(base, 1.0)
    assert on["k_ratio"] == pytest.approx(0.1)
    assert on["k_ref"] * on["k_ratio"] == pytest.approx(8e-13, rel=1e-12)
    assert on["k_ref"] == pytest.approx(8e-12) and on["c0"] == 2.0e4
    off = c.apply(base, 0.0)
    assert off["k_ratio"] == 1.0 and off["k_ref"] == pytest.approx(8e-13)
    assert base == {"c0": 2.0e4, "k_ref": 8e-13}                    # input not modified
    friction = candidates.by_name("contact friction").apply(base, 1.0)
    assert friction == base | {"mu_f": 0.3}


def test_fom_batches_keep_their_processes_and_the_order_of_the_jobs(short_protocols):
    """A parallel batch returns each job's own run (the same curves as a serial run), in
    the jobs' order; later batches reuse the started processes, which end with the block."""
    from oomech.discrepancy import workflow
    t = blind_data(short_protocols[:1], {})[0]
    a, b = {"c0": 1.6e4, "k_ref": 8e-13}, {"c0": 2.4e4, "k_ref": 8e-13}
    with workflow.FOM("coarse", workers=2, imaging=False, solver=BLIND_SOLVER) as fom:
        first = fom.batch([(t, a), (t, b)])
        pool = fom._pool._pool
        again = fom.batch([(t, b), (t, a)])
        assert pool is not None and fom._pool._pool is pool and fom.runs == 4
    assert fom._pool._pool is None
    serial = [workflow.fom_run(t, v, "coarse", imaging=False, solver=BLIND_SOLVER) for v in (a, b)]
    for got, want in ((first[0], serial[0]), (first[1], serial[1]), (again[0], serial[1]), (again[1], serial[0])):
        np.testing.assert_array_equal(got["force"], want["force"])
    assert np.max(np.abs(serial[1]["force"] - serial[0]["force"])) > 0.1 * np.max(np.abs(serial[0]["force"]))


def test_a_false_alarm_rate_outside_its_range_is_refused_before_any_work(tmp_path, capsys):
    from oomech.cli import main
    out = tmp_path / "out"
    assert main(["discrepancy", "missing_a.nc", "missing_b.nc", "--alpha", "0.7", "--out", str(out)]) == 2
    assert "--alpha" in capsys.readouterr().err and not out.exists()


def test_the_cli_can_leave_the_geometry_errors_out(tmp_path, monkeypatch):
    """``--no-geometry-errors`` hands the workflow settings without the nuisance candidates;
    by default they are in."""
    import types

    from oomech.cli import main
    from oomech.discrepancy import candidates, workflow
    seen = []

    class Stop(Exception):
        pass

    def fake(tg, settings, surrogate=None, progress=None):
        seen.append(settings.nuisances)
        raise Stop

    monkeypatch.setattr(workflow, "run", fake)
    monkeypatch.setattr("oomech.calibration.targets.load", lambda p: types.SimpleNamespace(tag=p))
    for extra in ([], ["--no-geometry-errors"]):
        with pytest.raises(Stop):
            main(["discrepancy", "a.nc", "b.nc", "--out", str(tmp_path / "out"), *extra])
    assert seen == [candidates.NUISANCES, ()]


class _FakeFOM:
    """The FOM's batch interface with a closed-form answer: force = k * delta(t) * D for
    values {"k": ...}, plus 1 uN for model "B" on indentation only; ZP volume constant."""
    def __init__(self):
        self.runs = 0

    def batch(self, jobs):
        from oomech.fom import protocol
        out = []
        for t, v in jobs:
            self.runs += 1
            d = protocol.from_file(t.protocol)(t.time)
            f = v["k"] * d * t.D + (1.0 if v.get("B") and t.case == "indentation" else 0.0)
            out.append({"force": f, "volume_zp": np.full(t.image_time.size, 0.99)})
        return out


def test_the_proposed_experiment_is_the_one_that_separates_the_fits_most():
    """Two models alike in compression and 1 uN apart in indentation, noise 0.1 uN: an
    indentation protocol ranks first, its separation the noise-weighted distance (10 per
    sample, sqrt(n) x 10 over n samples), and every menu protocol runs for both models."""
    from oomech.discrepancy import experiments
    t = blind_like()
    fom = _FakeFOM()
    prop = experiments.propose(fom, t, {"A": {"k": 0.1}, "B": {"k": 0.1, "B": True}}, noise_uN=0.1)
    menu = experiments.menu(t.D)
    assert fom.runs == 2 * len(menu) and len(prop["table"]) == len(menu)
    best = prop["best"]
    assert best["case"] == "indentation" and best["max_force_difference_uN"] == pytest.approx(1.0)
    (e,) = [m for m in menu if m.case == "indentation" and m.label == best["protocol"]]
    n = int(np.floor(e.times[-1] * 10.0)) + 1
    assert best["separation"] == pytest.approx(10.0 * np.sqrt(n))
    assert all(r["separation"] == pytest.approx(0.0) for r in prop["table"] if r["case"] == "compression")
    assert prop["models"] == ["A", "B"]


def blind_like():
    from oomech.calibration.targets import Target
    z = np.zeros(3)
    return Target("compression", "relaxation", np.arange(3.0), z, np.arange(3.0), z + 1, z + 1, 142.71, 14.43)


def test_menu_protocols_are_valid_histories_a_lab_can_run():
    """Every menu entry reads back as a protocol (from its own two-column text), starts
    at rest, stays below delta 0.65 and lasts at most about a minute and a half."""
    from oomech.discrepancy import experiments
    from oomech.fom import protocol
    for e in experiments.menu(142.71):
        p = protocol.Protocol(e.label, np.array(e.times), np.array(e.delta))
        again = np.loadtxt(e.text().splitlines())
        np.testing.assert_allclose(again[:, 0], p.times, rtol=1e-5)
        np.testing.assert_allclose(again[:, 1], p.delta, rtol=1e-5)
        assert p.delta.max() <= 0.65 and p.duration <= 90.0


def test_the_drawn_score_counts_only_effects_at_or_above_their_detection_limit():
    """The drawn benchmark's summary: an effect counts towards the above-limit rate where
    its strength reaches its candidate's limit; a reversed (negative) strength is read
    against the reversed direction's own limit, and a limit never reached (None) leaves
    the effect out."""
    bench = drawn_benchmark()

    def row(name, f, s, credit):
        return {"kind": "effect", "name": name, "strength_factor": f, "strength": s, "credit": credit,
                "claimed": False, "answer": name if credit else "none needed", "gap_shrink": 0.9, "seconds": 1.0}
    aniso, fric = "anisotropic permeability", "contact friction"
    rows = [row(fric, 0.4, 0.4, 0.0), row(fric, 0.8, 0.8, 1.0), row(aniso, 0.6, 0.6, 0.0),
            row(aniso, 0.9, -0.9, 1.0), row(aniso, 0.4, -0.4, 0.0)]
    limits = {fric: 0.5, aniso: None, f"{aniso} (reversed)": 0.5}
    s = bench.summary(rows, limits)
    assert s["effects_above_limit"] == 2 and s["effects_above_limit_named_rate"] == 1.0
    assert s["effects_named_rate"] == 0.4


def test_a_drawn_effect_is_read_against_the_limit_measured_at_the_shape_nearest_its_own(tmp_path):
    """With limits measured at several shapes (limits_by_shape), a case's limit is the one at
    the measured shape nearest its shape factor in log scale; a family measured at its
    reference shape only, and a case without a shape, keep the reference limit; a later
    limits file replaces an earlier one's entries, a candidate's shapes with them."""
    bench = drawn_benchmark()
    fric, damage = "contact friction", "zona damage"
    limits = {fric: 0.5, damage: 1.0}
    by_shape = {fric: {"0.4": 0.3, "1": 0.5, "10": 2.0}}
    def row(name, f, sf=None):
        return {"kind": "effect", "name": name, "strength_factor": f, "strength": f, "credit": 0.0,
                "answer": "none needed", "claimed": False, "gap_shrink": 0.0, "seconds": 1.0} | (
                    {} if sf is None else {"shape_factor": sf})
    assert bench.limit_at(row(fric, 0.58, 8.4), limits, by_shape) == 2.0      # log-nearest: 10
    assert bench.limit_at(row(fric, 0.58, 3.0), limits, by_shape) == 0.5      # 3 is nearer 1 than 10 in log
    assert bench.limit_at(row(fric, 0.58, 3.3), limits, by_shape) == 2.0
    assert bench.limit_at(row(fric, 0.58, 0.5), limits, by_shape) == 0.3
    assert bench.limit_at(row(fric, 0.58), limits, by_shape) == 0.5
    assert bench.limit_at(row(damage, 0.58, 8.4), limits, by_shape) == 1.0
    s = bench.summary([row(fric, 0.58, 8.4), row(fric, 0.58, 0.5)], limits, by_shape)
    assert s["effects_above_limit"] == 1
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps({"limits": limits, "limits_by_shape": by_shape}))
    b.write_text(json.dumps({"limits": {fric: 0.7}}))
    assert bench.read_limits([a]) == (limits, by_shape)
    assert bench.read_limits([a, b]) == ({fric: 0.7, damage: 1.0}, {})
    assert bench.read_limits([]) == (None, None)


def test_detection_limits_are_tabulated_per_shape_and_rows_without_a_shape_are_at_the_reference():
    """benchmarks/discrepancy_detection.py's table: a limit per candidate at its reference
    shape (rows written before shapes were measured count as that), and a limit per shape
    factor for a family measured at several; a reversed strength is its own curve."""
    import importlib.util
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "discrepancy_detection.py"
    spec = importlib.util.spec_from_file_location("discrepancy_detection", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    fric, aniso = "contact friction", "anisotropic permeability"
    def pt(name, f, rate, sf=None):
        return {"candidate": name, "factor": f, "rate": rate} | ({} if sf is None else {"shape_factor": sf})
    pts = [pt(fric, 0.3, 0.5), pt(fric, 0.5, 0.9), pt(fric, 1.0, 0.95),
           pt(fric, 0.5, 0.2, 10.0), pt(fric, 1.0, 0.95, 10.0), pt(fric, 2.0, 1.0, 10.0),
           pt(aniso, -0.5, 0.1), pt(aniso, -1.0, 0.95), pt(aniso, 1.0, 0.0)]
    t = bench.tabulate(pts)
    assert t["limits"] == {fric: 0.5, aniso: None, f"{aniso} (reversed)": 1.0}
    assert t["limits_by_shape"] == {fric: {"1": 0.5, "10": 1.0}}
    assert [p["factor"] for p in t["shape_curves"][fric]["10"]] == [0.5, 1.0, 2.0]
    assert set(bench.figure_curves(t)) == {fric, aniso, f"{aniso} (reversed)", f"{fric}, shape x10"}


def test_geometry_errors_are_weighed_beside_the_library_but_are_not_physics():
    """The stated geometry's errors (candidates.NUISANCES) scale the stated ZP thickness
    and diameter within GEOMETRY_SCALES' bounds (strength 0: as stated), enter the naming
    after the library unless the baseline refits their parameter, and an answer naming one
    says it is to be measured again, with the factor the data fit."""
    from oomech.discrepancy import candidates, workflow
    thick = candidates.by_name("ZP thickness error")
    base = {"c0": 2.0e4, "k_ref": 8e-13}
    assert thick.nuisance and not any(c.nuisance for c in candidates.LIBRARY)
    assert thick.apply(base, 0.0)["t_zp_scale"] == 1.0
    lo, hi = (thick.apply(base, s)["t_zp_scale"] for s in thick.bounds)
    assert lo == pytest.approx(1 / 1.2) and hi == pytest.approx(1.2)
    assert candidates.by_name("diameter error").apply(base, -1.0)["D_scale"] == pytest.approx(1 / 1.06)
    names = [c.name for c in workflow.candidates_of(workflow.Settings())]
    assert names == [c.name for c in candidates.LIBRARY] + ["ZP thickness error", "diameter error"]
    refit = workflow.Settings(free=("c0", "k_ref", "t_zp_scale"))
    assert "ZP thickness error" not in [c.name for c in workflow.candidates_of(refit)]
    lib = workflow.candidates_of(workflow.Settings())
    note = workflow.nuisance_note(["ZP thickness error"], lib, {"ZP thickness error": base | {"t_zp_scale": 0.9}})
    assert "not missing physics" in note and "times 0.900 (-10.0 %)" in note
    assert workflow.nuisance_note(["zona damage"], lib, {"zona damage": base}) == ""


def test_the_drawn_score_counts_the_right_geometry_error_as_no_claim():
    """A geometry decoy answered with the error of the geometry it changed is answered
    right; the other geometry error, a physical effect, or any name for a control is a
    claim; an ambiguous answer with one right name is half a claim."""
    bench = drawn_benchmark()
    decoy = {"kind": "decoy", "name": "geometry off", "geometry": {"t_zp": -0.11}}
    assert bench.score(decoy, "ZP thickness error") == {"credit": 1.0, "claimed": 0.0}
    assert bench.score(decoy, "diameter error")["claimed"] == 1.0
    assert bench.score(decoy, "anisotropic permeability")["claimed"] == 1.0
    assert bench.score(decoy, "ambiguous: anisotropic permeability or ZP thickness error")["claimed"] == 0.5
    assert bench.score(decoy, "unexplained") == {"credit": 1.0, "claimed": 0.0}
    control = {"kind": "control", "name": "none"}
    assert bench.score(control, "ZP thickness error")["claimed"] == 1.0
    assert bench.score(control, "none needed") == {"credit": 1.0, "claimed": 0.0}
