"""`oomech import`: a lab's CSV exports to the measurement schema (issue 46, item 1):
units named in the headers, trigger offsets and force baselines, sampling rates per
specimen, irregular image times, and a committed set of malformed files refused."""
import tomllib
from pathlib import Path

import numpy as np
import pytest

from oomech.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
BAD = ROOT / "examples" / "bad_measurements"


def _truth(t):
    """A relaxation-like force (uN): a power-law rise over a 10 s ramp, then a decay."""
    t = np.asarray(t, float)
    rise = 60.0 * np.clip(t / 10.0, 0, 1) ** 1.5
    return np.where(t <= 10.0, rise, 60.0 * (0.4 + 0.6 * np.exp(-(t - 10.0) / 8.0)))


def _lab_files(tmp_path, rng):
    """Two specimens as a lab exports them: A1 at 20 Hz in ms and mN, started 3.2 s
    before the loading with a 0.5 uN offset and an extra column; A2 at 7 Hz in s and uN,
    started 1.0 s before. Images at irregular times."""
    t1 = np.arange(0.0, 40.0, 0.05)
    F1 = _truth(t1 - 3.2) + 0.5 + rng.normal(0, 0.05, t1.size)
    t2 = np.arange(0.0, 36.0, 1 / 7)
    F2 = 1.1 * _truth(t2 - 1.0) + rng.normal(0, 0.05, t2.size)
    lines = ["specimen,time_ms,force_mN,temperature_C"]
    lines += [f"A1,{1e3 * a:.1f},{b * 1e-3:.8f},21.5" for a, b in zip(t1, F1)]
    lines += [f"A2,{1e3 * a:.1f},{b * 1e-3:.8f},21.4" for a, b in zip(t2, F2)]
    (tmp_path / "force.csv").write_text("\n".join(lines) + "\n")
    (tmp_path / "specimens.csv").write_text("specimen,D_um,t_zp_um\nA1,141.2,14.1\nA2,143.0,14.8\n")
    img1 = np.array([3.2, 8.0, 13.3, 20.1, 30.0])
    img2 = np.array([1.0, 6.1, 11.4, 18.0, 25.2, 33.0])
    v = ["specimen,time_s,volume_zp,volume_op"]
    v += [f"A1,{a:.2f},{1 - 0.004 * (a - 3.2):.5f},1.0" for a in img1]
    v += [f"A2,{a:.2f},{1 - 0.004 * (a - 1.0):.5f},1.0" for a in img2]
    (tmp_path / "volumes.csv").write_text("\n".join(v) + "\n")
    return tmp_path / "force.csv", tmp_path / "specimens.csv", tmp_path / "volumes.csv"


def test_import_finds_the_start_removes_the_baseline_and_resamples(tmp_path):
    from oomech.datasets import measurements

    f, s, v = _lab_files(tmp_path, np.random.default_rng(0))
    m = measurements.import_csv(f, s, v, protocol="relaxation")
    # starts within a fraction of a second of the truth (late by the time to rise above the noise)
    assert m.trigger_time.values[0] == pytest.approx(3.2, abs=0.3)
    assert m.trigger_time.values[1] == pytest.approx(1.0, abs=0.3)
    assert m.force_baseline.values[0] == pytest.approx(0.5, abs=0.05)
    assert abs(m.force_baseline.values[1]) < 0.05
    assert m.force_noise_sd.values == pytest.approx([0.05, 0.05], rel=0.3)
    assert np.allclose(np.diff(m.time.values), 0.1)
    # the common span: A2's record ends 35 s after its start, A1's 36.8 s after
    assert m.time.values[-1] == pytest.approx(35.0 - m.trigger_time.values[1] + 1.0, abs=0.2)
    # the curves once shifted: the 10 s peak and the hold, up to the start's lag
    lag = m.trigger_time.values - np.array([3.2, 1.0])
    for k, scale in enumerate((1.0, 1.1)):
        ref = scale * _truth(m.time.values + lag[k])
        assert np.max(np.abs(m.force.values[k] - ref)) < 0.5
    assert m.D.values.tolist() == [141.2, 143.0] and m.t_zp.values.tolist() == [14.1, 14.8]
    # images keep their own times, shifted alike, padded where a specimen has fewer
    assert m.image_time.shape == (2, 6) and np.isnan(m.image_time.values[0, 5])
    assert m.image_time.values[1, 0] == 0.0                    # taken at the true start, before the detected
    assert m.image_time.values[1, 1] == pytest.approx(6.1 - m.trigger_time.values[1], abs=1e-9)
    for var in m.variables.values():
        assert "units" in var.attrs


def test_an_imported_file_is_a_calibration_target(tmp_path):
    from oomech import io
    from oomech.calibration import targets
    from oomech.datasets import measurements

    f, s, v = _lab_files(tmp_path, np.random.default_rng(1))
    io.write_netcdf(measurements.import_csv(f, s, v), tmp_path / "m.nc")
    tg = targets.load(tmp_path / "m.nc")
    assert tg.D == pytest.approx(142.1) and tg.force.size > 300
    # the mean image curve on A2's six times (the specimen with the most images), each
    # specimen interpolated within its own span: A1 covers only the first five
    assert tg.image_time.size == 6
    sp = targets.load_specimens(tmp_path / "m.nc")
    assert [x.image_time.size for x in sp] == [5, 6]
    assert sp[0].volume_zp == pytest.approx(1 - 0.004 * np.array([0, 4.8, 10.1, 16.9, 26.8]), abs=1e-4)


def test_a_given_start_overrides_the_detection(tmp_path):
    from oomech.datasets import measurements

    f, s, v = _lab_files(tmp_path, np.random.default_rng(2))
    m = measurements.import_csv(f, s, t0=2.0)
    assert m.trigger_time.values.tolist() == [2.0, 2.0]
    s.write_text("specimen,D_um,t_zp_um,t0_s\nA1,141.2,14.1,3.2\nA2,143.0,14.8,1.0\n")
    m = measurements.import_csv(f, s)
    assert m.trigger_time.values.tolist() == [3.2, 1.0]


def _cases():
    return tomllib.loads((BAD / "cases.toml").read_text())["case"]


@pytest.mark.parametrize("case", _cases(), ids=lambda c: c["name"])
def test_each_committed_malformed_file_is_refused_naming_the_problem(case, tmp_path, capsys):
    from oomech import cli

    out = tmp_path / "m.nc"
    argv = ["import", str(BAD / case.get("force", "force_ok.csv")), "--specimens",
            str(BAD / case.get("specimens", "specimens.csv")), "--case", "compression", "--out", str(out)]
    if "volumes" in case:
        argv += ["--volumes", str(BAD / case["volumes"])]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert case["expect"] in err and "Traceback" not in err
    assert not out.exists() and not list(tmp_path.iterdir())           # nothing half-written


def test_the_committed_set_has_at_least_ten_kinds_and_the_valid_files_import(tmp_path):
    from oomech import cli

    assert len(_cases()) >= 10
    assert cli.main(["import", str(BAD / "force_ok.csv"), "--specimens", str(BAD / "specimens.csv"),
                     "--case", "compression", "--t0", "0", "--out", str(tmp_path / "m.nc")]) == 0


def test_import_refuses_bad_options(tmp_path):
    from oomech.datasets import measurements

    f, s = BAD / "force_ok.csv", BAD / "specimens.csv"
    with pytest.raises(InputError, match="--case"):
        measurements.import_csv(f, s, case="tension")
    with pytest.raises(InputError, match="--t0"):
        measurements.import_csv(f, s, t0=-1.0)
    with pytest.raises(InputError, match="--rate"):
        measurements.import_csv(f, s, rate_hz=0.0)
