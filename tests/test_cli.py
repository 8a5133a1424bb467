import json
import subprocess
import sys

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
