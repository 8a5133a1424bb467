"""docs/tutorial.md: its commands, run as written on the example's files.

The imports run in every test run. The calibration (the FOM in the loop on the graded
mesh, about 16 min on two cores) runs only when asked for:

    OOMECH_FULL=1 python -m pytest tests/test_tutorial.py
"""
import os
import shlex
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "docs" / "tutorial.md"


def tutorial_commands() -> list[list[str]]:
    """The ``oomech`` command lines of the tutorial's fenced code blocks, in order."""
    out, inside = [], False
    for line in TUTORIAL.read_text().splitlines():
        if line.startswith("```"):
            inside = not inside
        elif inside and line.startswith("oomech "):
            out.append(shlex.split(line)[1:])
    return out


@pytest.fixture
def lab(tmp_path, monkeypatch):
    """A copy of the example's files at the paths the tutorial names, as the working directory."""
    shutil.copytree(ROOT / "examples" / "own_experiment", tmp_path / "examples" / "own_experiment")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_the_tutorial_imports_its_files_as_written(lab):
    """The two import commands read the seven specimens of each protocol with the trigger
    times of the specimens table, onto one 10 Hz grid from the loading's start."""
    import xarray as xr

    from oomech import cli
    cmds = [c for c in tutorial_commands() if c[0] == "import"]
    assert len(cmds) == 2
    starts = {r.split(",")[0]: float(r.split(",")[3])
              for r in (lab / "examples/own_experiment/specimens.csv").read_text().split()[1:]}
    for c in cmds:
        assert cli.main(c) == 0
        with xr.open_dataset(c[c.index("--out") + 1]) as m:
            assert m.sizes["specimen"] == 7
            np.testing.assert_allclose(m.trigger_time.values,
                                       [starts[s] for s in m.attrs["specimen_labels"].split(", ")])
            np.testing.assert_allclose(np.diff(m.time.values), 0.1, rtol=1e-9)
            assert m.time.values[0] == 0.0


@pytest.mark.skipif(not os.environ.get("OOMECH_FULL"), reason="full-size run (the calibration, about 10 min, then "
                    "the folder pipeline with its discrepancy stage): OOMECH_FULL=1")
def test_the_tutorials_calibration_covers_the_known_values(lab):
    """Every command of the tutorial as written; the FOM-in-the-loop calibration's 95 %
    intervals of c0, c_f and k_ref cover the values the data were made from (truth.toml:
    the specimens' c0 scatters about it), and the FOM at the estimate explains the mean
    force with R^2 >= 0.99 on both protocols."""
    import json

    from oomech import cli
    for c in tutorial_commands():
        assert cli.main(c) == 0, c
    cal = [c for c in tutorial_commands() if c[0] == "calibrate"][0]
    out = Path(cal[cal.index("--out") + 1])
    res = json.loads((out / "calibration.json").read_text())
    assert res["route"] == "FOM in the loop"
    truth = tomllib.loads((lab / "examples/own_experiment/truth.toml").read_text())["parameters"]
    est = {e["name"]: e for e in res["estimates"]}
    assert set(est) == {"c0", "c_f", "k_ref"}
    for name, value in truth.items():
        lo, hi = est[name]["interval_95"]
        assert lo <= value <= hi, (name, value, lo, hi)
    for tag, q in res["quality"].items():
        assert q["r2_force"] >= 0.99, (tag, q)
