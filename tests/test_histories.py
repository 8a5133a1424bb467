"""The class of loading histories (issue 49, item 1): draws inside the class, refusals by
name, and a campaign whose samples each run a history of their own."""
import numpy as np
import pytest

from oomech.datasets import campaign, store
from oomech.datasets import spec as spec_mod
from oomech.errors import InputError
from oomech.fom import protocol
from oomech.fom.histories import HistoryClass
from oomech.fom.solver_table import FAST


def test_draws_stay_in_the_class_and_the_diameter_only_scales_their_times():
    c = HistoryClass()
    ramps, holds, downs = [], [], 0
    for i in range(400):
        p = c.draw(np.random.default_rng([5, i]), 142.7)
        assert c.outside(p, 142.7) == [], (p.times, p.delta)
        assert p.duration <= 1000.0 and p.delta.max() <= 0.65 and p.delta[0] == 0.0
        moving = [s for s in p.segments() if s[2]]
        ramps.append(len(moving))
        holds += [b - a for a, b, m in p.segments() if not m]
        downs += any(np.diff(p.delta) < 0)
        q = c.draw(np.random.default_rng([5, i]), 160.0)        # the same draw at the class's largest diameter
        np.testing.assert_array_equal(q.delta, p.delta)
        assert c.outside(q, 160.0) == []
        moving_q = np.array([b - a for a, b, m in q.segments() if m])
        np.testing.assert_allclose(moving_q, 160.0 / 142.7 * np.array([b - a for a, b, m in p.segments() if m]),
                                   rtol=1e-12)
    # every ramp count of the class is drawn, holds span decades, some histories unload
    assert set(ramps) == {1, 2, 3, 4}
    assert min(holds) < 3.0 and max(holds) > 100.0 and downs > 50
    again = c.draw(np.random.default_rng([5, 7]), 142.7)
    np.testing.assert_array_equal(again.times, c.draw(np.random.default_rng([5, 7]), 142.7).times)
    with pytest.raises(InputError, match="D_max = 160"):
        c.draw(np.random.default_rng(0), 170.0)


@pytest.mark.parametrize("D", [131.2, 142.71, 154.2])
def test_the_papers_protocols_are_in_the_class_over_the_reference_box(D):
    c = HistoryClass()
    assert c.outside(protocol.relaxation(D), D) == []
    assert c.outside(protocol.cyclic(D), D) == []


def test_a_history_outside_the_class_is_refused_naming_each_breach():
    c = HistoryClass()
    slow = protocol.cyclic(142.7, rate=0.02)
    why = c.outside(slow, 142.7)
    assert any("lasts" in w and "duration_max" in w for w in why)
    assert sum("0.02 um/s" in w for w in why) == 2                   # both ramps named
    deep = protocol.relaxation(142.7, delta=0.8, hold=600.0)
    why = c.outside(deep, 142.7)
    assert any("delta = 0.8" in w for w in why) and any("holds 600 s" in w for w in why)
    five = protocol.Protocol("five", np.arange(11.0) * 10.0, np.array([0, .1, .1, .2, .2, .3, .3, .4, .4, .5, .5]))
    assert c.outside(five, 142.7) == ["has 5 ramps, more than ramps_max = 4"]
    # a ramp split at an intermediate breakpoint (same rate, same direction) is one ramp
    split = protocol.Protocol("split", np.array([0.0, 5.0, 10.0, 20.0]), np.array([0.0, 0.1, 0.2, 0.2]))
    assert HistoryClass(ramps_max=1).outside(split, 142.7) == []
    with pytest.raises(InputError, match="protocol: outside the history class: unloads"):
        HistoryClass(unloading=False).check(protocol.cyclic(142.7, rate=5.0), 142.7)


def test_bad_class_options_are_refused_by_key(tmp_path):
    base = '[campaign]\nname = "h"\nsamples = 2\nmesh = "coarse"\nprotocols = []\n\n[[protocol]]\nkind = "history"\n'
    for extra, field in (("rate_max = 0.01", "protocol[0].rate_max"), ("ramps_max = 2.5", "protocol[0].ramps_max"),
                         ("unloading = 1", "protocol[0].unloading"), ("bends = 3", "protocol[0].bends"),
                         ("delta_max = 1.2", "protocol[0].delta_max")):
        (tmp_path / "s.toml").write_text(base + extra + "\n")
        with pytest.raises(InputError, match=field.replace("[", r"\[").replace("]", r"\]")):
            spec_mod.load(tmp_path / "s.toml")
    (tmp_path / "s.toml").write_text(base.replace("samples = 2", "samples = 2\nfields_samples = 1"))
    with pytest.raises(InputError, match="campaign.fields_samples"):
        spec_mod.load(tmp_path / "s.toml")


HISTORY_SPEC = """
[campaign]
name = "histories"
samples = 6
seed = 11
mesh = "xcoarse"
cases = ["compression"]
protocols = []
output_rate = 2.0
min_points = 4
hold_points = 4
split = [0.5, 0.25, 0.25]

[[protocol]]
kind = "history"
ramps_max = 3
rate_min = 20.0
rate_max = 60.0
hold_max = 2.0
delta_max = 0.3
duration_max = 8.0
min_change = 0.05

[vary.c0]
low = 1.5e4
high = 3.0e4
scale = "log"

[vary.D]
low = 130.0
high = 150.0

[solver]
{solver}
"""


@pytest.fixture(scope="module")
def history_campaign(tmp_path_factory):
    d = tmp_path_factory.mktemp("hist")
    solver = "\n".join(f"{k} = {v!r}" if not isinstance(v, str) else f'{k} = "{v}"' for k, v in FAST.items())
    (d / "spec.toml").write_text(HISTORY_SPEC.format(solver=solver))
    s = spec_mod.load(d / "spec.toml")
    return s, store.open_campaign(campaign.generate(s, d / "out", workers=1))


def test_a_history_spec_round_trips_and_takes_the_campaign_seed(history_campaign):
    s, _ = history_campaign
    (ps,) = s.protocols
    assert ps.label == "history" and dict(ps.options)["seed"] == 11
    again = spec_mod.parse(__import__("tomllib").loads(spec_mod.dumps(s)))
    assert again == s and again.hash == s.hash


def test_each_sample_runs_its_own_history_and_the_file_keeps_it(history_campaign):
    """The stored strain follows each sample's drawn history at its own diameter, every
    breakpoint is an output point, the curves are padded with NaN beyond their length,
    and the fixed-protocol surrogate refuses the file by name."""
    s, ds = history_campaign
    tag = "compression_history"
    assert list(ds[f"status_{tag}"].values) == ["ok"] * 6
    (ps,) = s.protocols
    shapes = set()
    for i in range(3):
        D = float(ds.param_D.values[i])
        prot = ps.build(D, i)
        assert HistoryClass(**{k: v for k, v in ps.options if k != "seed"}).outside(prot, D) == []
        k = np.isfinite(ds[f"knot_time_{tag}"].values[i])
        np.testing.assert_allclose(ds[f"knot_time_{tag}"].values[i, k], prot.times, rtol=1e-12)
        L = int(ds[f"length_{tag}"].values[i])
        t, delta = ds[f"time_{tag}"].values[i, :L], ds[f"delta_{tag}"].values[i, :L]
        np.testing.assert_allclose(delta, prot(t), atol=1e-6)         # float32 storage
        bp = ds[f"breakpoint_{tag}"].values[i]
        np.testing.assert_allclose(t[bp[bp >= 0]], prot.times, rtol=1e-9)
        assert np.all(np.isnan(ds[f"force_{tag}"].values[i, L:]))
        assert np.nanmax(ds[f"force_{tag}"].values[i, :L]) > 0.0
        shapes.add(prot.times.size)
    assert len(shapes) > 1 or len({tuple(ps.build(140.0, i).delta) for i in range(3)}) == 3    # not one history
    assert all("units" in ds[v].attrs for v in ds.variables)
    from oomech.surrogate import curves
    with pytest.raises(InputError, match="history campaign"):
        curves.from_campaign(ds)


def test_the_history_surrogate_reads_the_campaign_as_sequences(history_campaign):
    """One sequence per converged sample and case, on the sample's own points, inputs in the
    spec's unit box ([-1, 1], c0 log-scaled), with the sample's split."""
    from oomech.surrogate import history

    s, ds = history_campaign
    seqs, box, split = history.from_campaign(ds)
    assert seqs.n == 6 and seqs.cases == ("compression",) and box.names == ("c0", "D")
    for i in range(3):
        L = int(ds["length_compression_history"].values[i])
        assert seqs.time[i].size == L and seqs.outputs[i].shape == (L, 3)
        np.testing.assert_allclose(seqs.outputs[i][:, 0], ds["force_compression_history"].values[i, :L], rtol=1e-6)
        c0 = float(ds.param_c0.values[i])
        assert seqs.u[i, 0] == pytest.approx(2.0 * np.log(c0 / 1.5e4) / np.log(2.0) - 1.0)      # [-1, 1]
    assert list(split) == [str(x) for x in ds.split.values]


def test_the_history_model_trains_and_predicts_from_the_command_line(history_campaign, tmp_path, capsys):
    """``oomech surrogate train --history`` on the campaign, ``oomech surrogate predict
    --protocol FILE`` of a history in its class; one outside it is refused (exit 2) naming
    the breach, with nothing written."""
    from oomech.cli import main

    s, ds = history_campaign
    path = tmp_path / "c.nc"
    ds.to_netcdf(path)
    model = tmp_path / "h.npz"
    assert main(["surrogate", "train", str(path), "--history", "--members", "1", "--epochs", "5", "--hidden", "8",
                 "--out", str(model), "--metrics", str(tmp_path / "m.json")]) == 0
    n_train = int((ds.split.values == "train").sum())
    assert f"trained 1 members on {n_train} histories" in capsys.readouterr().out
    (tmp_path / "in.txt").write_text("0 0\n0.5 0.2\n1.5 0.2\n")          # 57 um/s at D = 142.71 um, a 1 s hold
    out = tmp_path / "pred.nc"
    assert main(["surrogate", "predict", str(model), "--protocol", str(tmp_path / "in.txt"), "--set", "c0=2e4",
                 "--out", str(out)]) == 0
    assert out.is_file()
    (tmp_path / "slow.txt").write_text("0 0\n5 0.2\n")
    assert main(["surrogate", "predict", str(model), "--protocol", str(tmp_path / "slow.txt"),
                 "--out", str(tmp_path / "no.nc")]) == 2
    assert "ramps at 5.708 um/s" in capsys.readouterr().err and not (tmp_path / "no.nc").exists()
    # screening under a lab protocol through the same file; the fixed-protocol form refuses it
    assert main(["screen", str(model), "--protocol", str(tmp_path / "in.txt"), "--n", "4",
                 "--out", str(tmp_path / "scr")]) == 0
    assert (tmp_path / "scr" / "screening_morris.nc").is_file()
    assert main(["screen", str(model), "--n", "4", "--out", str(tmp_path / "scr2")]) == 2
    assert "protocol" in capsys.readouterr().err and not (tmp_path / "scr2").exists()
