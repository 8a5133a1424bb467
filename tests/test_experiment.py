"""``oomech pipeline --data DIR``: a lab's folder through import, calibration, validation
and report (oomech.experiment)."""
import json
import shutil
from pathlib import Path

import pytest

from oomech import experiment
from oomech.cli import main
from oomech.errors import InputError

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "own_experiment"
CI_PLAN = """
specimens = "specimens.csv"
free = ["c0"]
mesh = "xcoarse"
max_nfev = 4
discrepancy = false

[[data]]
name = "ramp_hold"
force = "force_ramp_hold.csv"
volumes = "volumes_ramp_hold.csv"
case = "compression"
protocol = "ramp_hold.txt"
use = "calibrate"

[[data]]
name = "slow_cycle"
force = "force_slow_cycle.csv"
case = "compression"
protocol = "slow_cycle.txt"
use = "validate"
"""


def _folder(tmp_path, plan=CI_PLAN):
    d = tmp_path / "lab"
    shutil.copytree(EXAMPLE, d, ignore=shutil.ignore_patterns("experiment.toml", "truth.toml", "*.py"))
    (d / "experiment.toml").write_text(plan)
    return d


def test_the_example_plan_names_existing_files_and_both_uses():
    plan = experiment.load_plan(EXAMPLE)
    assert [d.use for d in plan.data] == ["calibrate", "validate"] and plan.free == ("c0", "c_f", "k_ref")
    assert all(d.force.is_file() and d.volumes.is_file() for d in plan.data)


@pytest.mark.parametrize("edit, field", [
    (lambda p: p.replace('case = "compression"', 'case = "tension"', 1), "data[0].case"),
    (lambda p: p.replace('use = "validate"', 'use = "fit"'), "data[1].use"),
    (lambda p: p.replace('free = ["c0"]', 'free = ["c0", "stiffness"]'), "free"),
    (lambda p: p.replace('"force_slow_cycle.csv"', '"missing.csv"'), "data[1].force"),
    (lambda p: p.replace("max_nfev = 4", "max_nfev = 4\nspeed = 2"), "speed"),
    (lambda p: p.replace('use = "calibrate"', 'use = "validate"'), "data"),
    (lambda p: p.replace('name = "slow_cycle"', 'name = "ramp_hold"'), "data[1].name"),
])
def test_a_bad_plan_is_refused_naming_the_file_and_key_before_any_output(tmp_path, capsys, edit, field):
    d = _folder(tmp_path, edit(CI_PLAN))
    with pytest.raises(InputError, match="experiment.toml: " + field.replace("[", r"\[").replace("]", r"\]")):
        experiment.load_plan(d)
    assert main(["pipeline", "--data", str(d), "--out", str(tmp_path / "out")]) == 2
    assert "experiment.toml" in capsys.readouterr().err and not (tmp_path / "out").exists()


def test_the_folder_is_calibrated_with_the_fom_and_the_other_file_predicted(tmp_path):
    """The lab's protocols are not a committed surrogate's: the FOM route, c0 near the
    virtual lab's matrix stiffness, the slow cycle predicted at the estimate, a report."""
    out = tmp_path / "out"
    assert main(["pipeline", "--data", str(_folder(tmp_path)), "--out", str(out), "--workers", "2"]) == 0
    s = json.loads((out / "experiment.json").read_text())
    assert s["route"] == "fom" and "no surrogate" in s["route_reason"]
    (c0,) = [e for e in s["estimates"] if e["name"] == "c0"]
    assert 0.8 * 22000 < c0["value"] < 1.2 * 22000 and c0["interval_95"][0] < c0["value"] < c0["interval_95"][1]
    assert s["quality"]["ramp_hold"]["r2_force"] > 0.95
    assert s["validation"]["slow_cycle"]["r2_force"] > 0.9
    assert list(s["sensitivity"]["share"]) == ["c0"]
    for f in ("import/ramp_hold.nc", "import/slow_cycle.nc", "calibration/fit.png", "calibration/parameters.toml",
              "validation.json", "report.html", "report.md"):
        assert (out / f).is_file(), f
    page = (out / "report.html").read_text()
    assert "data:image/png;base64" in page and "Pa" in page and "Validation" in page


def test_local_sensitivity_shares_the_jacobian_norms_and_lists_correlated_pairs():
    """Columns of norms 3 and 1 share 0.75 / 0.25; a Laplace correlation of -0.97 is listed
    as a pair, 0.5 is not."""
    import types

    import numpy as np
    fit = types.SimpleNamespace(jacobian=np.array([[3.0, 0.0], [0.0, 1.0]]))
    lap = types.SimpleNamespace(correlation=np.array([[1.0, -0.97], [-0.97, 1.0]]))
    out = experiment.local_sensitivity(fit, lap, ["c0", "k_ref"])
    assert out["share"] == pytest.approx({"c0": 0.75, "k_ref": 0.25})
    assert out["correlated_pairs"] == [{"a": "c0", "b": "k_ref", "r": -0.97}]
    lap.correlation = np.array([[1.0, 0.5], [0.5, 1.0]])
    assert experiment.local_sensitivity(fit, lap, ["c0", "k_ref"])["correlated_pairs"] == []
