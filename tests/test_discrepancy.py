"""Discrepancy workflow: the naming rule on linear problems, and blind tests on FOM data
with a hidden effect (short protocols, coarse mesh, one virtual oocyte per protocol)."""
import numpy as np
import pytest

from oomech.discrepancy import localise, naming
from oomech.fom.solver_table import FAST


def _linear_case(kind, seed=0, bounds=(0.0, 3.0)):
    rng = np.random.default_rng(seed)
    n = 600
    prot = np.repeat(np.array(["a", "b", "c"]), n // 3)
    t = np.linspace(0, 1, n // 3)
    J = np.column_stack([np.tile(t, 3), np.tile(t ** 2, 3)])
    S = {"one": np.tile(np.sin(6 * t), 3) * np.repeat([1.0, 0.5, 2.0], n // 3),
         "two": np.tile(np.exp(-5 * t), 3) * np.repeat([0.2, 1.0, 1.5], n // 3)}
    noise = 1e-3 * rng.standard_normal(n)
    r = noise + J @ np.array([0.01, -0.02])
    if kind == "one":
        r = r + 0.8 * S["one"]
    if kind == "other":
        r = r + 0.5 * np.tile(np.cos(17 * t), 3) * np.repeat([1.0, -1.0, 0.3], n // 3)
    w = np.ones(n)
    base = naming.score("baseline", r, J, None, prot, w)
    scores = [naming.score(k, r, J, v, prot, w, bounds) for k, v in S.items()]
    return naming.decide(base, scores, adequate=(kind == "none"))


def test_naming_rule_on_linear_problems():
    d = _linear_case("one")
    assert d.answer == "one" and d.scores[0].strength == pytest.approx(0.8, rel=0.02)
    assert _linear_case("none").answer == "none needed"
    assert _linear_case("other").answer == "unexplained"


def test_a_candidate_pinned_at_its_bound_is_not_named():
    """The hidden effect at strength 0.8 but an admissible range [0, 0.5]: its signature
    still fits best, at the bound, which is no explanation by an effect of that range."""
    d = _linear_case("one", bounds=(0.0, 0.5))
    assert d.scores[0].name == "one" and d.scores[0].at_bound
    assert d.scores[0].strength == pytest.approx(0.5)
    assert d.answer == "unexplained" and "pinned" in d.reason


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


def check_blind_case(plan, hidden, expected):
    from oomech.discrepancy import workflow
    res = workflow.run(blind_data(plan, hidden), workflow.Settings(free=("c0", "k_ref"), solver=BLIND_SOLVER))
    assert res.answer == expected, res.reason
    assert res.baseline["c0"] == pytest.approx(2.0e4, rel=0.03)
    if hidden:
        held = [g for g in res.gap if g["held_out"] and g["quantity"] == "force"]
        before, after = sum(g["before"] for g in held), sum(g["after"] for g in held)
        assert after <= 0.5 * before, res.gap


# The two blind cases are the suite's longest tests (about 7 min each on 2 cores): one
# class each, so that pytest-xdist's --dist=loadscope can run them on two workers.
@pytest.mark.slow
class TestBlindNoHiddenEffect:
    def test_nothing_is_added_when_nothing_is_hidden(self, short_protocols):
        check_blind_case(short_protocols, {}, "none needed")


@pytest.mark.slow
class TestBlindHiddenFriction:
    def test_hidden_friction_is_named_and_the_gap_shrinks(self, short_protocols):
        check_blind_case(short_protocols, {"mu_f": 0.3}, "contact friction")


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
