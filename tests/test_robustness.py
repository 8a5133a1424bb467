"""Nothing hangs, nothing mixes, nothing fails late (issue 47): the step floor and the
wall-time budget, the campaign folder's lock and identity, corrupt parts set aside,
output paths checked before the work, inputs outside the physics refused, and loaders fed
random and bit-flipped bytes."""
import json
import os
import subprocess
import sys
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from oomech import io
from oomech.errors import InputError

ROOT = Path(__file__).resolve().parents[1]


# -- 1. a run that never ends ------------------------------------------------------------

def test_a_step_that_converges_only_ever_shorter_stops_at_the_floor():
    """A step converges only when it is shorter than a limit that shrinks after every
    accepted step (as at the contact stall of issue 47): before the floor, the cut count
    restarted after each tiny accepted step and the run never ended."""
    from oomech.fom import protocol as P, solver

    prot = P.Protocol("p", np.array([0.0, 1.0]), np.array([0.0, 0.1]))
    limit = {"dt": 0.01}
    calls = {"n": 0}
    accepted = []

    def attempt(t, t_next, moving, history):
        calls["n"] += 1
        if calls["n"] > 20000:
            raise RuntimeError("the step control did not stop")
        return (t_next - t) < limit["dt"], 3, "no convergence", None

    def accept(t, t_next, result):
        accepted.append(t_next)
        limit["dt"] *= 0.3
        return None

    status, reason, cuts = solver.march(prot, solver.Stepping(), attempt, accept)
    assert status == "failed" and "dt_min" in reason
    assert accepted and accepted[-1] < 1.0 and cuts > 0          # what converged is kept


def test_a_run_that_keeps_failing_stops_after_max_failures_with_what_converged():
    """Every step longer than 0.02 s fails (each failure cut and retried, then the steps
    grow again: never max_cuts in a row): without a cap the run gets through with dozens
    of failures; with max_failures = 4 it stops at the fifth, failed, with the steps before
    it accepted."""
    from oomech.fom import protocol as P, solver

    prot = P.Protocol("p", np.array([0.0, 1.0]), np.array([0.0, 0.1]))

    def run(stepping):
        calls, accepted = {"n": 0}, []

        def attempt(t, t_next, moving, history):
            calls["n"] += 1
            return t_next - t <= 0.02, 3, "no convergence", None

        def accept(t, t_next, result):
            accepted.append(t_next)

        return solver.march(prot, stepping, attempt, accept), accepted

    (status, _, cuts), accepted = run(solver.Stepping())
    assert status == "ok" and cuts > 20 and accepted[-1] == 1.0
    full = accepted
    (status, reason, cuts), accepted = run(solver.Stepping(max_failures=4))
    assert status == "failed" and cuts == 5 and "more than max_failures = 4" in reason
    assert 5 <= len(accepted) < len(full) and accepted == full[:len(accepted)]   # what converged, kept


def test_max_failures_in_a_solver_table_is_checked_and_0_switches_it_off():
    from oomech.discrepancy import workflow
    from oomech.fom.solver_table import solver_settings

    assert solver_settings({"max_failures": 8}) == ({}, {"max_failures": 8})
    assert solver_settings({"max_failures": 0}) == ({}, {"max_failures": None})
    with pytest.raises(InputError, match="solver.max_failures"):
        solver_settings({"max_failures": 2.5})
    # the discrepancy workflow caps its runs unless its solver table says otherwise
    assert workflow.solver_table(workflow.Settings()) == {"max_failures": 8, "newton_maxiter": 12}
    assert workflow.solver_table(workflow.Settings(solver=(("max_failures", 0),), newton_maxiter=None)) == \
        {"max_failures": 0}
    assert workflow.solver_table(workflow.Settings(max_failures=None, newton_maxiter=None)) is None
    with pytest.raises(InputError, match="solver.max_failures"):      # before any run
        workflow.run([], workflow.Settings(max_failures=-1))
    with pytest.raises(InputError, match="solver.newton_maxiter"):
        workflow.run([], workflow.Settings(newton_maxiter=0))


def test_the_discrepancy_runs_newton_cap_cuts_no_step_of_a_converging_run():
    """The workflow's runs cut a step after 12 Newton iterations, not 25. On the coarse
    mesh at Table 1 no step needs more, so none is cut: the run is the uncapped one,
    step for step."""
    from oomech.discrepancy import workflow
    from oomech.fom.simulate import simulate

    table = workflow.solver_table(workflow.Settings())
    capped = simulate("compression", "relaxation", mesh="coarse", solver=table)
    assert capped.attrs["status"] == "ok" and capped.attrs["n_step_cuts"] == 0
    assert int(capped["newton_iterations"].max()) <= table["newton_maxiter"]


def test_a_run_over_its_wall_budget_stops_failed_with_what_converged(tmp_path):
    import xarray as xr

    out = tmp_path / "run.nc"
    r = subprocess.run([sys.executable, "-m", "oomech.cli", "simulate", "--mesh", "coarse", "--quiet",
                        "--max-wall", "0.5", "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 3, r.stderr
    assert "wall-time budget of 0.5 s" in r.stderr
    with xr.open_dataset(out) as ds:
        assert ds.attrs["status"] == "failed"
        assert 0 < float(ds.step_time[-1]) < 100.0
        assert np.all(np.isfinite(ds.force_step.values))


def test_wall_budget_and_floor_refuse_bad_values():
    from oomech.fom.simulate import simulate
    from oomech.fom.solver_table import solver_settings

    with pytest.raises(InputError, match="max_wall"):
        simulate(mesh="coarse", max_wall=-1.0)
    with pytest.raises(InputError, match="solver.dt_min"):
        solver_settings({"dt_min": 0.0})
    assert solver_settings({"dt_min": 1e-6}) == ({}, {"dt_min": 1e-6})


# -- 2. campaign folders do not mix -----------------------------------------------------

SPEC = """
[campaign]
name = "robust"
samples = {samples}
sampler = "lhs"
seed = 3
mesh = "coarse"
cases = ["compression"]
protocols = [{protocols}]
output_rate = 5.0

[vary.c0]
low = 1.0e4
high = 2.5e4
"""


def _spec(tmp_path, samples=2, protocols='"prot.txt"', name="spec.toml"):
    from oomech.datasets import spec as spec_mod

    p = tmp_path / name
    p.write_text(SPEC.format(samples=samples, protocols=protocols))
    return spec_mod.load(p)


def test_a_second_writer_is_refused_naming_the_holder(tmp_path):
    from oomech.datasets import lock

    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / lock.NAME).write_text(json.dumps({"host": os.uname().nodename, "pid": holder.pid,
                                                 "started": "2026-12-22T00:00:00", "spec_hash": "abc"}))
        with pytest.raises(InputError, match=f"process {holder.pid}"):
            with lock.held(out):
                pass
    finally:
        holder.kill()
        holder.wait()
    # the holder is gone: its lock is stale and taken over, and released after
    with lock.held(out, "def") as path:
        assert json.loads(path.read_text())["pid"] == os.getpid()
    assert not (out / lock.NAME).exists()


def test_two_specs_into_one_folder_the_second_is_refused(tmp_path):
    from oomech.datasets import campaign

    (tmp_path / "prot.txt").write_text("0 0\n0.5 0.05\n1.5 0.05\n")
    a = _spec(tmp_path)
    b = _spec(tmp_path, samples=3, name="b.toml")
    out = tmp_path / "out"
    campaign._check_folder(a, (out / "parts").mkdir(parents=True) or out)
    with pytest.raises(InputError, match="different campaign"):
        campaign._check_folder(b, out)


def test_the_spec_identity_covers_the_protocol_file_contents(tmp_path):
    (tmp_path / "prot.txt").write_text("0 0\n0.5 0.05\n1.5 0.05\n")
    a = _spec(tmp_path)
    (tmp_path / "prot.txt").write_text("0 0\n0.5 0.05\n30 0.05\n")
    with pytest.raises(InputError, match="changed since the campaign spec was read"):
        a.protocols[0].build(140.0)
    b = _spec(tmp_path)
    assert a.hash != b.hash


def test_a_folder_of_another_fom_revision_is_refused(tmp_path, monkeypatch):
    from oomech import fom
    from oomech.datasets import campaign

    (tmp_path / "prot.txt").write_text("0 0\n0.5 0.05\n1.5 0.05\n")
    a = _spec(tmp_path)
    out = tmp_path / "out"
    (out / "parts").mkdir(parents=True)
    campaign._check_folder(a, out)
    assert json.loads((out / "spec.json").read_text())["fom_revision"] == fom.REVISION
    monkeypatch.setattr(fom, "REVISION", fom.REVISION + 1)
    with pytest.raises(InputError, match="FOM revision"):
        campaign._check_folder(a, out)


def test_a_truncated_part_is_set_aside_and_recomputed(tmp_path):
    import xarray as xr

    from oomech.datasets import campaign

    parts = tmp_path / "parts"
    good = xr.Dataset({"force": ("time", np.ones(3), {"units": "uN"})},
                      coords={"time": ("time", np.arange(3.0), {"units": "s"})}, attrs={"status": "ok"})
    io.write_netcdf(good, parts / "s000000_a.nc")
    io.write_netcdf(good, parts / "s000001_a.nc")
    b = (parts / "s000001_a.nc").read_bytes()
    (parts / "s000001_a.nc").write_bytes(b[: len(b) // 3])
    moved = campaign.set_aside_corrupt_parts(parts)
    assert [m.name for m in moved] == ["s000001_a.nc.corrupt"]
    assert sorted(p.name for p in parts.glob("*.nc")) == ["s000000_a.nc"]


def test_a_campaign_records_a_sample_over_its_time_limit_as_failed_and_goes_on(tmp_path):
    from oomech.datasets import campaign, store

    (tmp_path / "prot.txt").write_text("0 0\n0.5 0.05\n1.5 0.05\n")
    s = _spec(tmp_path, samples=2)
    ds = store.open_campaign(campaign.generate(s, tmp_path / "out", workers=1, task_time_limit=1e-3))
    tag = "compression_prot"
    assert list(ds[f"status_{tag}"].values) == ["failed", "failed"]
    assert all("wall-time budget" in r for r in ds[f"reason_{tag}"].values)
    assert not (tmp_path / "out" / ".lock").exists()


# -- 3. errors come before the work, in one line ---------------------------------------

def test_an_output_under_an_existing_file_is_refused_before_the_work(tmp_path):
    (tmp_path / "afile").write_text("x")
    r = subprocess.run([sys.executable, "-m", "oomech.cli", "simulate", "--mesh", "coarse", "--quiet",
                        "--out", str(tmp_path / "afile" / "run.nc")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "--out" in r.stderr and "is a file" in r.stderr and "Traceback" not in r.stderr
    assert r.stderr.count("\n") == 1


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_an_output_in_a_read_only_folder_is_refused_before_the_work(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(InputError, match="cannot write"):
            io.check_output(ro / "x" / "run.nc", "--out")
    finally:
        ro.chmod(0o755)


def test_an_io_failure_in_a_command_is_one_line_and_an_exit_code(tmp_path, monkeypatch, capsys):
    from oomech import cli

    def boom(args):
        raise PermissionError(13, "Permission denied", str(tmp_path / "x.nc"))

    parser = cli.build_parser()
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    parser._subparsers._group_actions[0].choices["strip"].set_defaults(func=boom)
    assert cli.main(["strip", "--out", str(tmp_path / "x.nc")]) == cli.IO_EXIT_CODE
    err = capsys.readouterr().err
    assert err == f"oomech: error: Permission denied: {tmp_path / 'x.nc'}\n"


# -- 4. values that used to pass quietly -------------------------------------------------

@pytest.mark.parametrize("value", ["nan", "inf", "-5"])
def test_surrogate_refuses_inputs_outside_the_physics_even_when_flagging(value):
    from oomech.surrogate import modelfile

    m = modelfile.load(ROOT / "datasets/reference/surrogate.npz").with_out_of_box("flag")
    with pytest.raises(InputError, match="c0"):
        m.to_dataset("compression", "relaxation", {"c0": float(value)})


def _measurement(force=None):
    import xarray as xr

    t = np.arange(0.0, 2.0, 0.1)
    F = np.outer([1.0, 1.1], t) if force is None else force
    return xr.Dataset({"force": (("specimen", "time"), F, {"units": "uN"}),
                       "volume_zp": (("specimen", "image"), np.full((2, 3), 0.9), {"units": "1"}),
                       "image_time": (("specimen", "image"), np.tile([0.0, 1.0, 1.9], (2, 1)), {"units": "s"}),
                       "D": ("specimen", [140.0, 142.0], {"units": "um"}),
                       "t_zp": ("specimen", [14.0, 14.5], {"units": "um"})},
                      coords={"time": ("time", t, {"units": "s"})},
                      attrs={"kind": "measurement", "case": "compression", "protocol": "relaxation"})


def test_an_implausible_measured_force_is_refused():
    from oomech.calibration import targets

    ds = _measurement()
    assert targets.from_measurement(ds).force.size == 20
    F = ds.force.values.copy()
    F[1, 7] = 8e155                          # an exponent bit flipped
    with pytest.raises(InputError, match="data: force.*plausible"):
        targets.from_measurement(ds.assign(force=(("specimen", "time"), F, {"units": "uN"})))
    with pytest.raises(InputError, match="data: force"):
        targets.specimens(ds.assign(force=(("specimen", "time"), F, {"units": "uN"})))


def test_dataset_info_peak_force_comes_from_converged_runs_only(toy_campaign):
    import xarray as xr

    from oomech.datasets import store

    ds = store.open_campaign(toy_campaign)
    tag = [v[7:] for v in ds.data_vars if v.startswith("status_")][0]
    F = ds[f"force_{tag}"].values.copy()
    status = ds[f"status_{tag}"].values.copy()
    peak_ok = np.nanmax(F[status == "ok"])
    F[0, 3] = 4551.0
    status[0] = "failed"
    ds2 = ds.assign({f"force_{tag}": (ds[f"force_{tag}"].dims, F, ds[f"force_{tag}"].attrs),
                     f"status_{tag}": (ds[f"status_{tag}"].dims, status, ds[f"status_{tag}"].attrs)})
    line = [x for x in store.info(ds2).splitlines() if x.strip().startswith(tag)][0]
    peak_ok2 = np.nanmax(F[status == "ok"])
    assert f"{peak_ok2:.4g} uN" in line and "4551" not in line
    assert isinstance(ds2, xr.Dataset) and peak_ok2 <= peak_ok


# -- loaders fed random and bit-flipped bytes --------------------------------------------

def _loaders(tmp_path):
    """name -> (original bytes, loader(path) returning a comparable summary of the result)."""
    from oomech.calibration import targets
    from oomech.datasets import spec as spec_mod, store
    from oomech.fom import protocol as P
    from oomech.rom import modelfile as rom_file
    from oomech.surrogate import modelfile

    m = tmp_path / "meas.nc"
    io.write_netcdf(_measurement(), m)
    (tmp_path / "prot.txt").write_text("0 0\n0.5 0.05\n1.5 0.05\n")
    (tmp_path / "spec.toml").write_text(SPEC.format(samples=2, protocols='"relaxation"'))
    campaign = ROOT / "datasets/reference/substepped/fields/campaign.nc"

    def camp(p):
        ds = store.open_campaign(p)
        return (ds.attrs["spec_hash"], float(np.nansum([ds[v].values.sum() for v in ds.data_vars
                                                        if ds[v].dtype.kind == "f"])))

    return {
        "campaign": (campaign.read_bytes(), camp),
        "measurement": (m.read_bytes(), lambda p: float(targets.load(p).force.sum())),
        "model": ((ROOT / "datasets/reference/surrogate.npz").read_bytes(),
                  lambda p: float(modelfile.load(p).coef_scale.sum())),
        "rom": ((ROOT / "datasets/reference/rom_compression_relaxation.npz").read_bytes(),
                lambda p: float(rom_file.load(p).Y.sum())),
        "spec": ((tmp_path / "spec.toml").read_bytes(), lambda p: spec_mod.load(p).hash),
        "protocol": ((tmp_path / "prot.txt").read_bytes(), lambda p: float(P.from_file(p).delta.sum())),
    }


@pytest.fixture(scope="module")
def loaders(tmp_path_factory):
    return _loaders(tmp_path_factory.mktemp("fuzz"))


@pytest.mark.parametrize("name", ["campaign", "measurement", "model", "rom", "spec", "protocol"])
# derandomize: the same examples on every run (OOMECH_FUZZ_SEED=random draws new ones). A
# randomly drawn bit flip of the campaign file once made the HDF5 library loop (CI of
# 2026-12-25); the netCDF probe refuses such a file after its time limit, cut here to 5 s
@settings(max_examples=int(os.environ.get("OOMECH_FUZZ_EXAMPLES", "12")), deadline=None,
          derandomize=os.environ.get("OOMECH_FUZZ_SEED") != "random",
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_loaders_refuse_damaged_bytes_cleanly(name, loaders, tmp_path, data):
    """Random bytes, a truncation or flipped bits: each loader refuses with InputError or
    reads a result (equal to the original where the format carries checksums: npz)."""
    original, load = loaders[name]
    kind = data.draw(st.sampled_from(["random", "truncate", "flip"]))
    if kind == "random":
        b = data.draw(st.binary(max_size=2048))
    elif kind == "truncate":
        b = original[: data.draw(st.integers(0, len(original) - 1))]
    else:
        arr = bytearray(original)
        for _ in range(data.draw(st.integers(1, 4))):
            i = data.draw(st.integers(0, len(arr) - 1))
            arr[i] ^= 1 << data.draw(st.integers(0, 7))
        b = bytes(arr)
    suffix = {"campaign": ".nc", "measurement": ".nc", "model": ".npz", "rom": ".npz", "spec": ".toml",
              "protocol": ".txt"}[name]
    p = tmp_path / f"damaged{suffix}"
    p.write_bytes(b)
    try:
        with mock.patch.object(io, "PROBE_TIMEOUT_S", 5.0):
            result = load(p)
    except InputError:
        return
    if name in ("model", "rom"):
        assert result == load_original(loaders, name, tmp_path)


def _looping_campaign(tmp_path):
    """A committed campaign with one bit flipped (byte 4038, bit 3) that the HDF5 library reads forever."""
    b = bytearray((ROOT / "datasets/reference/substepped/fields/campaign.nc").read_bytes())
    b[4038] ^= 1 << 3
    p = tmp_path / "loops.nc"
    p.write_bytes(bytes(b))
    return p


def test_a_campaign_the_netcdf_library_loops_on_is_refused_after_the_probe_time_limit(tmp_path):
    """One flipped bit (byte 4038, bit 3 of a committed campaign) makes the HDF5 library read
    forever; the loader refuses the file naming the campaign instead of hanging."""
    from oomech.datasets import store

    p = _looping_campaign(tmp_path)
    with mock.patch.object(io, "PROBE_TIMEOUT_S", 3.0), \
            pytest.raises(InputError, match=r"campaign: .*loops.nc is damaged: the netCDF library was still reading"):
        store.open_campaign(p)


def test_a_probe_left_behind_by_a_killed_parent_ends_on_its_cpu_budget(tmp_path):
    """The probe's child caps its own CPU time (RLIMIT_CPU), so a reader looping on a damaged
    file ends with SIGXCPU even where no parent is left to stop it."""
    import signal

    pytest.importorskip("resource")
    p = _looping_campaign(tmp_path)
    r = subprocess.run([sys.executable, "-c", io._PROBE, str(p), "2"], capture_output=True, timeout=60)
    assert r.returncode == -signal.SIGXCPU


def test_the_probe_time_limit_grows_with_the_file_size(tmp_path, monkeypatch):
    """A reader slower than the limit is stopped at PROBE_TIMEOUT_S + size / PROBE_BYTES_PER_S."""
    monkeypatch.setattr(io, "_PROBE", "import time; time.sleep(30)")
    monkeypatch.setattr(io, "PROBE_TIMEOUT_S", 0.5)
    monkeypatch.setattr(io, "PROBE_BYTES_PER_S", 1000.0)
    p = tmp_path / "big.nc"
    p.write_bytes(bytes(1500))
    with pytest.raises(InputError, match=r"data: .* after 2 s"):
        io.probe_netcdf(p, "data")


def load_original(loaders, name, tmp_path):
    original, load = loaders[name]
    p = tmp_path / f"original_{name}"
    p.write_bytes(original)
    return load(p)


def test_a_model_file_with_a_flipped_byte_in_its_compressed_data_is_refused(tmp_path):
    import zipfile

    from oomech.surrogate import modelfile

    src = ROOT / "datasets/reference/surrogate.npz"
    with zipfile.ZipFile(src) as z:
        info = max(z.infolist(), key=lambda i: i.compress_size)       # the largest array
    b = bytearray(src.read_bytes())
    i = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra) + info.compress_size // 2
    b[i] ^= 0x10
    p = tmp_path / "flipped.npz"
    p.write_bytes(bytes(b))
    with pytest.raises(InputError, match="model: .*not a readable surrogate file"):
        modelfile.load(p)


@pytest.mark.parametrize("change", [{"protocols": None}, {"fixed": [1, 2]}, {"protocols": "x"},
                                    {"layers": "3"}, {"tags": [1]}])
def test_a_model_header_of_the_wrong_shape_is_refused_naming_the_model(tmp_path, change):
    from oomech import npzfile
    from oomech.surrogate import modelfile

    arrays, h = npzfile.read(ROOT / "datasets/reference/surrogate.npz", "model", modelfile.FORMAT,
                             modelfile.FORMAT_VERSION, "surrogate")
    h = dict(h)
    for k, v in change.items():
        if v is None:
            del h[k]
        else:
            h[k] = v
    p = npzfile.write(tmp_path / "bad.npz", arrays, h)
    with pytest.raises(InputError, match="model: .*malformed header"):
        modelfile.load(p)
