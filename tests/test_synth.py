"""Synthetic experiment: measurement schema, image volumes, no truth in the output."""
import numpy as np
import pytest
import xarray as xr

from oomech.cli import main


def test_synth_writes_a_measurement_without_the_truth(tmp_path):
    prot = tmp_path / "ramp.csv"
    prot.write_text("0, 0\n3, 0.3\n5, 0.3\n")
    out, rec = tmp_path / "m.nc", tmp_path / "rec.json"
    assert main(["synth", "--n", "2", "--protocol", str(prot), "--set", "c0=20000", "--out", str(out),
                 "--record", str(rec), "--mesh", "xcoarse"]) == 0
    with xr.open_dataset(out) as m:
        assert m.sizes["specimen"] == 2
        for name, v in m.variables.items():
            assert "units" in v.attrs, name
        assert not any(k.startswith("param") for k in list(m.variables) + list(m.attrs))
        assert "20000" not in str(m.attrs) and "c0" not in str(m.attrs)
        v = m.volume_zp.values
        assert np.allclose(v[:, 0], 1.0)                    # the first image is the reference
        assert np.all(v[:, -1] < 0.97)                      # compressed ZP loses volume
        assert np.all(np.abs(m.volume_op.values - 1) < 5e-3)  # OP: image noise only
        assert np.allclose(np.diff(m.time.values), 0.1)
        assert float(m.force.max()) > 1.0
    assert "truth" in rec.read_text()


def test_a_hidden_effect_changes_the_data_but_is_never_written(tmp_path):
    import json
    prot = tmp_path / "ramp.csv"
    prot.write_text("0, 0\n3, 0.3\n5, 0.3\n")
    plain, hid, rec = tmp_path / "plain.nc", tmp_path / "hidden.nc", tmp_path / "rec.json"
    args = ["synth", "--n", "1", "--protocol", str(prot), "--noise", "0", "--seed", "3", "--mesh", "xcoarse"]
    assert main(args + ["--out", str(plain)]) == 0
    assert main(args + ["--out", str(hid), "--hidden", "mu_f=0.5", "--record", str(rec)]) == 0
    with xr.open_dataset(plain) as a, xr.open_dataset(hid) as b:
        assert float(b.force.max()) > 1.005 * float(a.force.max())        # friction stiffens
        assert "mu_f" not in str(b.attrs) and not any("mu_f" in v for v in b.variables)
    assert json.loads(rec.read_text())["hidden_effect"] == {"mu_f": 0.5}
    assert main(args + ["--out", str(tmp_path / "bad.nc"), "--hidden", "mu_f=-1"]) == 2
    assert not (tmp_path / "bad.nc").exists()


def test_synth_takes_the_fom_solver_table_into_the_record_only(tmp_path, capsys):
    """Virtual oocytes on the accurate time integration (--substeps, the local-error
    control): the same specimens as the fast integration (solver_table.FAST, spelled as
    options), measured differently by its time-discretisation error; the table goes to the
    record, not the data."""
    import json
    prot = tmp_path / "ramp.csv"
    prot.write_text("0, 0\n3, 0.3\n5, 0.3\n")
    plain, acc, rec = tmp_path / "plain.nc", tmp_path / "acc.nc", tmp_path / "rec.json"
    args = ["synth", "--n", "1", "--protocol", str(prot), "--noise", "0", "--seed", "3", "--mesh", "xcoarse"]
    assert main(args + ["--out", str(plain), "--substeps", "1", "--fibre-scheme", "lagged", "--fibre-stretch", "end",
                        "--force-tol", "0", "--volume-tol", "0"]) == 0
    assert main(args + ["--out", str(acc), "--substeps", "8", "--force-tol", "0.5", "--volume-tol", "5e-4",
                        "--record", str(rec)]) == 0
    with xr.open_dataset(plain) as a, xr.open_dataset(acc) as b:
        assert float(a.D[0]) == float(b.D[0])                      # the same specimen
        diff = float(np.abs(b.force - a.force).max()) / float(a.force.max())
        # both at the default ramp steps: the fibre update alone moves them (measured 7.1e-4
        # of the peak; the same table in both would give 0)
        assert 1e-4 < diff < 0.2, diff
        assert "substeps" not in str(b.attrs) and "tol" not in str(b.attrs)
    assert dict(json.loads(rec.read_text())["spec"]["solver"]) == {"viscous_substeps": 8, "force_tol": 0.5,
                                                                 "volume_tol": 5e-4}
    assert main(args + ["--out", str(tmp_path / "bad.nc"), "--substeps", "0"]) == 2
    assert "--substeps" in capsys.readouterr().err
    assert not (tmp_path / "bad.nc").exists()


def test_fom_model_measures_volumes_like_the_data(tmp_path):
    """Calibration's FOM model images its volumes the way synth measured the data (same
    pixels, same cubature): at the truth, without scatter, they coincide exactly; the exact
    FE volumes differ by the imaging's systematic error."""
    from oomech.calibration import models, targets
    from oomech.datasets import synth
    from oomech.fom.parameters import Parameters
    from oomech.errors import InputError
    from oomech.surrogate.curves import InputBox

    (tmp_path / "p.txt").write_text("0 0\n3 0.4\n6 0.4\n")
    spec = synth.SynthSpec(n_specimens=1, protocol=str(tmp_path / "p.txt"), scatter=(), D_sd=0.0, t_zp_sd=0.0,
                           force_noise_uN=0.0, pixel_um=1.0, mesh="xcoarse")
    meas, _ = synth.generate(spec, truth=Parameters({"c0": 2.0e4}))
    t = targets.from_measurement(meas)
    assert t.pixel_um == 1.0
    box = InputBox(("c0",), np.array([1e4]), np.array([4e4]), np.array([True]))
    space = models.ParameterSpace(box, ("c0",), {})
    u = space.unit_of({"c0": 2.0e4})
    imaged = models.FomModel(box, [t], space, mesh="xcoarse").predict(u[None, :])[0]
    exact = models.FomModel(box, [t], space, mesh="xcoarse", imaging=False).predict(u[None, :])[0]
    assert np.allclose(imaged["volume_zp"][0], t.volume_zp, rtol=0, atol=1e-12)
    assert np.allclose(imaged["force"][0], t.force, rtol=0, atol=1e-9)
    bias = np.max(np.abs(exact["volume_zp"][0] - t.volume_zp))
    assert bias > 1e-4           # the imaging error the exact volumes would leave in the fit
    # the FOM of a solver table: every run and every derived copy use it
    fm = models.FomModel(box, [t], space, mesh="xcoarse", imaging=False, solver={"viscous_substeps": 2})
    fm.predict(u[None, :])
    assert fm.runs[-1][2].attrs["viscous_substeps"] == 2
    assert fm.on_steps([None]).solver == fm.with_exact_volumes().solver == {"viscous_substeps": 2}
    with pytest.raises(InputError, match=r"solver\.viscous_substeps"):
        models.FomModel(box, [t], space, solver={"viscous_substeps": 0})
