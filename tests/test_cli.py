import json
import subprocess
import sys

import numpy as np
import pytest

from oomech.cli import main


def test_strip_command_writes_netcdf_json_png(tmp_path):
    import xarray as xr

    out = tmp_path / "strip.nc"
    assert main(["strip", "--stretch", "1.2", "--out", str(out)]) == 0
    ds = xr.open_dataset(out)
    for name, var in ds.variables.items():
        assert "units" in var.attrs, name
    assert 61.5 <= ds.attrs["theta_min_deg"] <= 65.0
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["volume_increasing"] is True
    assert out.with_suffix(".png").stat().st_size > 1000
    ds.close()


@pytest.mark.parametrize("args,field", [
    (["--set", "c3=0.4"], "c3"), (["--set", "N=31"], "N"), (["--set", "phi_s_ref=1.5"], "phi_s_ref"),
    (["--stretch", "0.9"], "--stretch"), (["--set", "nope=1"], "nope"),
])
def test_bad_input_exit_2_and_nothing_written(tmp_path, args, field):
    out = tmp_path / "x.nc"
    proc = subprocess.run([sys.executable, "-m", "oomech.cli", "strip", "--out", str(out), *args],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert field in proc.stderr
    assert list(tmp_path.iterdir()) == []


def _short_protocol(tmp_path):
    f = tmp_path / "ramp.csv"
    f.write_text("0, 0\n2, 0.15\n3, 0.15\n")
    return f


def test_simulate_and_fields_commands(tmp_path, capsys):
    import xarray as xr

    out = tmp_path / "run.nc"
    prot = _short_protocol(tmp_path)
    assert main(["simulate", "--mesh", "coarse", "--protocol", str(prot), "--fields", "--quiet",
                 "--substeps", "4", "--force-tol", "0.3", "--volume-tol", "0", "--fibre-scheme", "lagged",
                 "--fibre-stretch", "end", "--out", str(out)]) == 0
    line = capsys.readouterr().out
    assert "peak force" in line and "xi" in line and "wall time" in line
    with xr.open_dataset(out) as ds:
        assert ds.attrs["status"] == "ok" and "u_r" in ds and "J" in ds
        assert ds.attrs["viscous_substeps"] == 4 and ds.attrs["step_force_tol_uN"] == 0.3
        assert ds.attrs["viscous_scheme"] == "lagged" and ds.attrs["viscous_stretch"] == "end"
        assert ds.attrs["step_volume_tol"] == 0.0                      # switched off
        assert float(ds.J.isel(step_time=-1).where(ds.element_in_zp == 1).min()) < 0.99
        assert float(ds.force.max()) > 0
    assert main(["fields", str(out), "--out", str(tmp_path / "f")]) == 0
    files = {p.name for p in (tmp_path / "f").iterdir()}
    assert {"fields.pvd", "fields.xdmf", "J.png", "fields_0000.vtu", "derived.nc"} <= files
    with xr.open_dataset(tmp_path / "f" / "derived.nc") as d:
        # compressed: the nucleus outline is flattened along the load and widened
        ref, dfm = d.nucleus_ref.values, d.nucleus_def.values
        assert np.ptp(dfm[1]) < np.ptp(ref[1]) and dfm[0].max() > ref[0].max()
        assert np.all(np.diff(d.t_hat.values) >= 0)
    import meshio
    m = meshio.read(tmp_path / "f" / "fields_0003.vtu")
    assert m.cells[0].type == "triangle6" and "J" in m.cell_data and "displacement" in m.point_data


@pytest.mark.parametrize("args,field", [
    (["--set", "c0=-1"], "c0"), (["--D", "-3"], "D"), (["--protocol", "missing.csv"], "protocol"),
    (["--penalty", "0"], "penalty"), (["--substeps", "0"], "substeps"), (["--force-tol", "-1"], "force-tol"),
])
def test_simulate_bad_input_exit_2_and_nothing_written(tmp_path, args, field):
    out = tmp_path / "x.nc"
    proc = subprocess.run([sys.executable, "-m", "oomech.cli", "simulate", "--mesh", "coarse", "--quiet",
                           "--out", str(out), *args], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert field in proc.stderr
    assert not out.exists()


def test_simulate_bad_protocol_file(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("0, 0\n1, 1.2\n")
    out = tmp_path / "x.nc"
    proc = subprocess.run([sys.executable, "-m", "oomech.cli", "simulate", "--mesh", "coarse", "--quiet",
                           "--protocol", str(bad), "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 2 and "protocol.delta" in proc.stderr and not out.exists()


def test_simulate_failure_exit_3_keeps_converged_part(tmp_path):
    import xarray as xr

    from oomech import tolerances

    out = tmp_path / "run.nc"
    with tolerances.override(newton_maxiter=1):
        code = main(["simulate", "--mesh", "coarse", "--protocol", str(_short_protocol(tmp_path)),
                     "--quiet", "--out", str(out)])
    assert code == 3
    with xr.open_dataset(out) as ds:
        assert ds.attrs["status"] == "failed" and ds.attrs["reason"]
        assert all(bool(ds[v].notnull().all()) for v in ds.data_vars)


def test_params_lists_every_parameter_with_its_unit_and_range(capsys):
    from oomech.cli import main
    from oomech.fom.parameters import SPECS

    assert main(["params"]) == 0
    out = capsys.readouterr().out.splitlines()
    names = {line.split()[0] for line in out[1:-1]}
    assert names == set(SPECS) | {"D", "t_zp"}
    c0 = next(line for line in out if line.startswith("c0 "))
    assert "16450" in c0 and "Pa" in c0 and "(0, inf)" in c0
    assert main(["params", "nope"]) == 2


def test_every_option_help_shows_its_default_or_choices():
    from oomech.cli import _with_defaults_in_help, build_parser

    text = _with_defaults_in_help(build_parser())._subparsers._group_actions[0].choices["simulate"].format_help()
    assert "(default: 142.71)" in " ".join(text.split())
    assert "one of compression, indentation (default: compression)" in " ".join(text.split())


def test_missing_optional_dependency_exits_5_naming_its_extra(monkeypatch, capsys):
    """A command that needs an optional package not installed (SALib, say) stops with
    exit code 5 and one line naming the extra that installs it; a missing module that is
    no optional dependency stays a traceback (a bug, not a set-up step)."""
    from oomech.cli import fom as cli_fom

    def needs(name):
        def cmd(args):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return cmd
    monkeypatch.setattr(cli_fom, "cmd_params", needs("SALib.analyze"))
    assert main(["params"]) == 5
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "SALib" in err and "pip install 'oomech[screen]'" in err
    monkeypatch.setattr(cli_fom, "cmd_params", needs("no_such_module_anywhere"))
    with pytest.raises(ModuleNotFoundError):
        main(["params"])
