"""Campaigns: spec validation, Dask generation, resume after a kill, failures, storage."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from oomech import tolerances
from oomech.datasets import campaign, sampling, spec as spec_mod, store
from oomech.errors import InputError

SPEC = """
[campaign]
name = "tiny"
samples = {samples}
sampler = "lhs"
seed = 2
mesh = "xcoarse"
cases = ["compression"]
protocols = []
split = [0.5, 0.25, 0.25]
output_rate = 5.0

[[protocol]]
kind = "relaxation"
rate = 20.0
delta = 0.15
hold = 2.0

[vary.c0]
low = 1.0e4
high = 2.5e4
scale = "log"

[vary.D]
low = 135.0
high = 150.0
{extra}
"""


def write_spec(tmp_path, samples=4, extra=""):
    p = tmp_path / "spec.toml"
    p.write_text(SPEC.format(samples=samples, extra=extra))
    return p


def test_spec_validation_names_the_key(tmp_path):
    good = spec_mod.load(write_spec(tmp_path))
    assert good.samples == 4 and [r.name for r in good.vary] == ["c0", "D"]
    bad = {
        "vary.c0.low": "[vary.c0]\nlow = -1.0\nhigh = 2.0\n",
        "vary.nope": "[vary.nope]\nlow = 1.0\nhigh = 2.0\n",
        "campaign.sampler": None,
        "solver.foo": "[solver]\nfoo = 1\n",
        "solver.viscous_substeps": "[solver]\nviscous_substeps = 2.5\n",
        "solver.force_tol": "[solver]\nforce_tol = -1.0\n",
    }
    for key, extra in bad.items():
        txt = SPEC.format(samples=4, extra="")
        if key == "campaign.sampler":
            txt = txt.replace('sampler = "lhs"', 'sampler = "grid"')
        elif key == "vary.c0.low":
            txt = txt.replace("[vary.c0]\nlow = 1.0e4\nhigh = 2.5e4\nscale = \"log\"\n", extra)
        else:
            txt += extra
        (tmp_path / "b.toml").write_text(txt)
        with pytest.raises(InputError, match=key.replace(".", r"\.")):
            spec_mod.load(tmp_path / "b.toml")


def test_simulate_refuses_a_bad_solver_table():
    from oomech.fom.simulate import simulate
    with pytest.raises(InputError, match=r"solver\.viscous_substeps"):
        simulate("compression", "relaxation", mesh="coarse", solver={"viscous_substeps": 0})
    with pytest.raises(InputError, match=r"solver\.bogus"):
        simulate("compression", "relaxation", mesh="coarse", solver={"bogus": 1})
    with pytest.raises(InputError, match=r"solver\.viscous_scheme.*lagged, implicit"):
        simulate("compression", "relaxation", mesh="coarse", solver={"viscous_scheme": "explicit"})


def test_solver_table_splits_into_tolerances_and_stepping(tmp_path):
    from oomech import tolerances
    from oomech.fom.solver import Stepping
    s = spec_mod.load(write_spec(tmp_path, extra="[solver]\nviscous_substeps = 8\nforce_tol = 0.5\nnewton_maxiter = 30.0\n"
                                                 "viscous_scheme = \"implicit\"\n"))
    tol, step = spec_mod.solver_settings(s.solver)
    assert tol == {"viscous_substeps": 8, "newton_maxiter": 30, "viscous_scheme": "implicit"} and step == {"force_tol": 0.5}
    assert all(type(v) is int for k, v in tol.items() if k != "viscous_scheme")
    with tolerances.override(**tol):
        assert tolerances.get().viscous_substeps == 8
    assert Stepping(**step).force_tol == 0.5


def test_a_zero_tolerance_switches_the_error_control_off_and_old_tables_get_their_defaults():
    """0 for force_tol / volume_tol is "off" (None); a negative value is refused naming the
    field and the allowed values. A table of FOM revision 1 or 2 is completed with that
    revision's defaults (solver_table.FAST), one of revision 3 with its ramp steps
    (REVISION3), one of revision 4 with its ramp cap on slow segments (REVISION4), one of
    revision 5 is itself."""
    from oomech.fom.solver_table import FAST, REVISION3, REVISION4, of_revision, solver_settings
    assert solver_settings({"force_tol": 0, "volume_tol": 0.0})[1] == {"force_tol": None, "volume_tol": None}
    with pytest.raises(InputError, match=r"solver\.force_tol.*or 0 \(off\)"):
        solver_settings({"force_tol": -1.0})
    with pytest.raises(InputError, match=r"solver\.viscous_stretch.*end, path"):
        solver_settings({"viscous_stretch": "start"})
    acc = {"viscous_substeps": 8, "force_tol": 0.5}
    old = of_revision(acc, 1)
    assert old == FAST | acc and old["viscous_scheme"] == "lagged" and old["max_delta_step"] == 0.02
    assert of_revision(acc, 3) == REVISION3 | acc and of_revision(None, 3) == REVISION3
    assert of_revision(None, 4) == {"slow_factor": 1.0, "force_rtol": 0, "volume_tol": 5e-4}
    assert of_revision(acc, 5) == acc
    assert of_revision({"max_delta_step": 0.01}, 3) == REVISION3 | {"max_delta_step": 0.01}
    assert of_revision(acc, 4) == REVISION4 | acc


def test_the_scored_setting_of_the_defaults_is_the_defaults():
    """benchmarks/fom_convergence.py scores the defaults by a name; that name's mesh and
    solver table give the same tolerances and Stepping as simulate() without flags, so
    its JSON is the defaults' score (and revisions 3's and 4's names give theirs)."""
    import dataclasses
    import importlib.util

    from oomech import tolerances
    from oomech.fom import mesh, solver
    from oomech.fom.solver_table import REVISION3, REVISION4, solver_settings
    path = Path(__file__).resolve().parent.parent / "benchmarks" / "fom_convergence.py"
    spec = importlib.util.spec_from_file_location("fom_convergence_settings", path)
    fc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fc)

    def resolved(level, table):
        tol, step = solver_settings(table)
        with tolerances.override(**tol):
            return level, dataclasses.asdict(tolerances.get()), dataclasses.replace(solver.Stepping(), **step)

    defaults = resolved(mesh.DEFAULT_LEVEL, None)
    assert resolved(*fc.SETTINGS["implicit2-path-ramp0.0025-slow2-tol0.5r0.02v2.5e-4-graded-layers"]) == defaults
    assert resolved(*fc.SETTINGS["implicit2-path-ramp0.0025-tol0.5-graded-layers"]) == resolved(mesh.DEFAULT_LEVEL,
                                                                                                  REVISION4)
    assert resolved(*fc.SETTINGS["implicit2-path-ramp0.005-tol0.5-graded"]) == resolved("graded", REVISION3)
    assert resolved("graded", REVISION3) != defaults


def test_the_committed_score_of_the_defaults_covers_every_reference_and_is_within_the_goal():
    """benchmarks/fom_convergence_layers_adaptive.json scores the defaults' setting on every
    reference committed in benchmarks/fom_convergence/ (a new reference must be scored
    before the README's count can grow), each curve within 1 % of the peak force and
    0.3 pp of ZP volume, as its own flag and the README's goal row say; and the campaign
    grid's score (fom_convergence_layers.json) covers them too."""
    import json
    import re

    root = Path(__file__).resolve().parent.parent / "benchmarks"
    name = re.compile(r"^(.+)_((?:compression|indentation)_(?:relaxation|cyclic))$")
    refs = {"/".join(name.match(p.stem).groups()) for p in (root / "fom_convergence").glob("*.nc")}
    scored = json.loads((root / "fom_convergence_layers_adaptive.json").read_text())
    curves = scored["settings"]["implicit2-path-ramp0.0025-slow2-tol0.5r0.02v2.5e-4-graded-layers"]["curves"]
    assert refs and set(curves) == refs == set(scored["reference"])
    assert all(r["force_error_max_pct"] <= 1.0 and r["volume_zp_error_max_pp"] <= 0.3 for r in curves.values())
    grid_scores = json.loads((root / "fom_convergence_layers.json").read_text())["settings"]
    on_grid = set(grid_scores["grid240s120h80-graded-layers"]["curves"]) | set(
        c for c in grid_scores["grid240h80-graded-layers"]["curves"] if c.endswith("relaxation"))
    assert refs <= on_grid


def test_the_reference_campaign_steps_on_a_scored_grid():
    """datasets/reference/converged/spec.toml's [steps] and mesh are the setting
    grid240s120h80-graded-layers of benchmarks/fom_convergence.py, whose relaxation step
    times are grid240h80's (so that setting's relaxation scores are this grid's), and whose
    cycles take half the intervals."""
    import importlib.util

    from oomech.datasets import grid
    root = Path(__file__).resolve().parent.parent
    spec = importlib.util.spec_from_file_location("fom_convergence_grid", root / "benchmarks" / "fom_convergence.py")
    fc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fc)
    s = spec_mod.load(root / "datasets" / "reference" / "converged" / "spec.toml")
    name = "grid240s120h80-graded-layers"
    assert dict(s.steps) == fc.STEP_RULES[name] and s.mesh == fc.STEP_MESH[name]
    new, old = grid.GridRule(**fc.STEP_RULES[name]), grid.GridRule(**fc.STEP_RULES["grid240h80-graded-layers"])
    for ps in s.protocols:
        prot = ps.build(s.reference_D)
        a, b = grid.unit_nodes(prot, new), grid.unit_nodes(prot, old)
        if ps.label.endswith("relaxation"):
            assert all(np.array_equal(x, y) for x, y in zip(a, b))
        else:
            assert [len(x) - 1 for x in a] == [(len(y) - 1) // 2 for y in b] == [120, 120]


def test_the_defaults_are_the_converged_setting_and_are_recorded(tmp_path):
    """simulate() without solver flags runs the graded-layers mesh, 2 implicit fibre
    sub-steps along the path, ramp steps of delta 0.0025 (0.005 on slow moving segments) and
    the local-error control (FOM revision 5), and says so in the attributes; FAST's table
    restores the old ones."""
    from oomech.fom import REVISION, protocol
    from oomech.fom.simulate import simulate
    from oomech.fom.solver_table import FAST
    prot = protocol.Protocol("short", np.array([0.0, 1.0]), np.array([0.0, 0.05]))
    ds = simulate("compression", prot)
    a = ds.attrs
    assert REVISION == 5 and a["status"] == "ok" and a["mesh_level"] == "graded-layers"
    assert (a["viscous_scheme"], a["viscous_substeps"], a["viscous_stretch"]) == ("implicit", 2, "path")
    assert a["step_force_tol_uN"] == 0.5 and a["step_volume_tol"] == 2.5e-4
    assert ds.sizes["step_time"] - 1 >= 20                  # delta 0.05 in steps of at most 0.0025
    assert (a["step_max_delta"], a["step_slow_rate_per_s"], a["step_slow_factor"]) == (0.0025, 0.005, 2.0)
    assert a["step_force_rtol"] == 0.02
    b = simulate("compression", prot, mesh="coarse", solver=FAST).attrs
    assert (b["viscous_scheme"], b["viscous_substeps"], b["viscous_stretch"]) == ("lagged", 1, "end")
    assert b["step_force_tol_uN"] == 0.0 and b["step_volume_tol"] == 0.0


def test_design_is_seeded_and_in_range(tmp_path):
    s = spec_mod.load(write_spec(tmp_path, samples=64))
    a, b = sampling.design(s), sampling.design(s)
    assert np.array_equal(a["c0"], b["c0"])
    assert a["c0"].min() >= 1e4 and a["c0"].max() <= 2.5e4 and a["D"].min() >= 135
    # LHS: one point per stratum in each dimension
    u = (np.log(a["c0"]) - np.log(1e4)) / (np.log(2.5e4) - np.log(1e4))
    assert sorted(np.floor(u * 64).astype(int)) == list(range(64))
    lab = sampling.split(64, (0.5, 0.25, 0.25), 2)
    assert [int(np.sum(lab == k)) for k in sampling.SPLITS] == [32, 16, 16]


def test_generate_end_to_end_and_idempotent(tmp_path):
    txt = write_spec(tmp_path, samples=3).read_text().replace("output_rate = 5.0", "output_rate = 5.0\nfields_samples = 2\nfields_snapshots = 5\nhold_points = 10")
    (tmp_path / "spec.toml").write_text(txt)
    s = spec_mod.load(tmp_path / "spec.toml")
    path = campaign.generate(s, tmp_path / "out", workers=2)
    ds = store.open_campaign(path)
    tag = "compression_" + s.protocols[0].label
    assert list(ds[f"status_{tag}"].values) == ["ok"] * 3
    F = ds[f"force_{tag}"].values
    L = ds[f"length_{tag}"].values
    t = ds[f"time_{tag}"].values
    bp = ds[f"breakpoint_{tag}"].values
    D = ds.param_D.values
    for i in range(3):      # every breakpoint is a point: ramp end at 0.15 D / 20 um/s, hold of 2 s
        assert t[i, bp[1]] == pytest.approx(0.15 * D[i] / 20.0, rel=1e-12)
        assert t[i, bp[2]] == pytest.approx(0.15 * D[i] / 20.0 + 2.0, rel=1e-12)
        assert t[i, 1] - t[i, 0] == pytest.approx((t[i, bp[1]]) / 16)               # min_points = 16
        assert t[i, bp[1] + 1] - t[i, bp[1]] == pytest.approx(0.05, rel=1e-9)      # hold_first
        assert np.nanargmax(F[i]) == bp[1]                                        # the peak is at the ramp end
    for i in range(3):
        assert np.all(np.isfinite(F[i, :L[i]])) and np.all(np.isnan(F[i, L[i]:]))
    assert np.all(np.nanmax(F, axis=1) > 0)
    mtime = {p.name: p.stat().st_mtime for p in (tmp_path / "out" / "parts").iterdir()}
    campaign.generate(s, tmp_path / "out", workers=1)          # nothing to redo
    assert {p.name: p.stat().st_mtime for p in (tmp_path / "out" / "parts").iterdir()} == mtime
    assert "3 ok" in store.info(ds)
    # resume from the compact campaign file alone (parts deleted, e.g. a fresh clone)
    import shutil
    shutil.rmtree(tmp_path / "out" / "parts")
    assert campaign.restore_parts(s, tmp_path / "out") == 3
    again = store.open_campaign(campaign.assemble(s, tmp_path / "out"))
    np.testing.assert_allclose(again[f"force_{tag}"].values, ds[f"force_{tag}"].values, rtol=1e-6)
    import xarray as xr
    with xr.open_dataset(tmp_path / "out" / f"fields_{tag}.nc") as f:
        # 5 points evenly spread over the aligned grid plus the breakpoint at the ramp end
        assert f.x.shape[:2] == (2, 6) and f.x.dtype == np.float32
        assert ds[f"breakpoint_{tag}"].values[1] in f.snapshot_point.values
        assert f.x.encoding["chunksizes"][0] == 1                # streamable by sample
        u_end = f.x.values[:, -1, : f.attrs["n_u"]]
        assert np.all(np.isfinite(f.x.values)) and np.abs(u_end).max() > 1.0   # deformed snapshots
        assert np.allclose(f.x.values[:, 0], 0.0)                                # reference state
        x_first = f.x.values.copy()
    # the field snapshots are not committed: from the campaign file alone (a fresh clone),
    # generate reruns the samples that should have kept them, and only those
    shutil.rmtree(tmp_path / "out" / "parts")
    shutil.rmtree(tmp_path / "out" / "parts_fields")
    (tmp_path / "out" / f"fields_{tag}.nc").unlink()
    campaign.generate(s, tmp_path / "out", workers=1)
    assert sorted(p.name for p in (tmp_path / "out" / "parts_fields").iterdir()) == [
        f"s{i:06d}_{tag}.nc" for i in range(2)]
    for i in range(3):          # samples 0 and 1 ran again, sample 2 (no fields wanted) was restored
        with xr.open_dataset(tmp_path / "out" / "parts" / f"s{i:06d}_{tag}.nc") as d:
            assert ("restored_from" in d.attrs) == (i == 2)
    with xr.open_dataset(tmp_path / "out" / f"fields_{tag}.nc") as f:
        np.testing.assert_allclose(f.x.values, x_first, rtol=0, atol=1e-5 * np.abs(x_first).max())


def test_kill_and_resume(tmp_path):
    spec = write_spec(tmp_path, samples=4)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "oomech.cli", "dataset", "generate", str(spec), "--out", str(out),
           "--workers", "1", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    parts = out / "parts"
    t0 = time.time()
    while time.time() - t0 < 120 and (not parts.exists() or len(list(parts.glob("*.nc"))) < 1):
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    n_before = len(list(parts.glob("*.nc")))
    assert 1 <= n_before < 4
    assert not list(parts.glob("*.tmp"))            # no half-written part survives as a result
    assert subprocess.run(cmd, capture_output=True).returncode == 0
    ds = store.open_campaign(out / "campaign.nc")
    tag = [v for v in ds.data_vars if v.startswith("status_")][0]
    assert list(ds[tag].values) == ["ok"] * 4
    assert len(list(parts.glob("*.nc"))) == 4


def test_failed_sample_is_recorded_not_fatal(tmp_path):
    s = spec_mod.load(write_spec(tmp_path, samples=2, extra="[solver]\nnewton_maxiter = 1\nmax_cuts = 0\n"))
    ds = store.open_campaign(campaign.generate(s, tmp_path / "out", workers=1))
    tag = "compression_" + s.protocols[0].label
    assert set(ds[f"status_{tag}"].values) == {"failed"}
    assert all("Newton" in r for r in ds[f"reason_{tag}"].values)


def test_loading_rejects_foreign_and_truncated_files(tmp_path):
    import xarray as xr
    foreign = tmp_path / "foreign.nc"
    xr.Dataset({"a": ("x", np.zeros(3), {"units": "1"})}).to_netcdf(foreign)
    with pytest.raises(InputError, match="oomech_campaign"):
        store.open_campaign(foreign)
    trunc = tmp_path / "trunc.nc"
    trunc.write_bytes(foreign.read_bytes()[:100])
    with pytest.raises(InputError, match="truncated or corrupted"):
        store.open_campaign(trunc)
    with pytest.raises(InputError, match="not found"):
        store.open_campaign(tmp_path / "none.nc")


@pytest.fixture
def loopback_cluster():
    """A real 'dask scheduler' and one 'dask worker' (with its nanny) on loopback; yields
    the scheduler address."""
    import shutil
    import socket

    dask = shutil.which("dask")
    if dask is None:
        pytest.skip("dask command line not installed")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    addr = f"tcp://127.0.0.1:{port}"
    sched = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    work = subprocess.Popen([dask, "worker", addr, "--nthreads", "1", "--nworkers", "1", "--no-dashboard"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        from distributed import Client
        with Client(addr, timeout=60, set_as_default=False) as c:
            c.wait_for_workers(1, timeout=60)
        yield addr
    finally:
        work.terminate()
        sched.terminate()
        work.wait(30)
        sched.wait(30)


def test_existing_cluster_by_address(tmp_path, loopback_cluster):
    """A campaign on an existing cluster, reached by its address."""
    s = spec_mod.load(write_spec(tmp_path, samples=2))
    ds = store.open_campaign(campaign.generate(s, tmp_path / "out", scheduler=loopback_cluster))
    tag = "compression_" + s.protocols[0].label
    assert list(ds[f"status_{tag}"].values) == ["ok", "ok"]


def _campaign_like(n, nt, statuses, seed):
    import xarray as xr
    rng = np.random.default_rng(seed)
    tag = "compression_relaxation"
    F = rng.uniform(0, 100, (n, nt))
    L = rng.integers(0, nt + 1, n)
    for i in range(n):
        F[i, L[i]:] = np.nan
    data = {f"{v}_{tag}": (("sample", f"point_{tag}"), F * (1 if v == "force" else 0.01), {"units": "1"})
            for v in ("time", "force", "volume_zp", "volume_op", "delta")}
    data[f"status_{tag}"] = ("sample", np.array(statuses[:n]), {"units": "1"})
    data[f"length_{tag}"] = ("sample", L, {"units": "1"})
    data["param_c0"] = ("sample", rng.uniform(1e4, 2e4, n), {"units": "Pa"})
    data["split"] = ("sample", np.array(["train"] * n), {"units": "1"})
    return xr.Dataset(data, coords={"sample": ("sample", np.arange(n), {"units": "1"}),
                                    f"point_{tag}": (f"point_{tag}", np.arange(nt), {"units": "1"})},
                      attrs={"oomech_campaign": 1, "spec": "{}", "spec_hash": "x", "version": "0",
                             "cases": '["compression"]', "protocols": '["relaxation"]'})


from hypothesis import given, settings, strategies as st   # noqa: E402


@settings(max_examples=15, deadline=None)
@given(n=st.integers(1, 6), nt=st.integers(1, 40), seed=st.integers(0, 10_000),
       statuses=st.lists(st.sampled_from(["ok", "failed", "missing"]), min_size=6, max_size=6))
def test_campaign_schema_round_trip(tmp_path_factory, n, nt, seed, statuses):
    from oomech import io
    ds = _campaign_like(n, nt, statuses, seed)
    p = tmp_path_factory.mktemp("rt") / "c.nc"
    enc = {v: {"dtype": "float32", "zlib": True} for v in ds.data_vars if ds[v].ndim == 2}
    io.write_netcdf(ds, p, encoding=enc)
    back = store.open_campaign(p)
    tag = "compression_relaxation"
    np.testing.assert_allclose(back[f"force_{tag}"].values, ds[f"force_{tag}"].values.astype(np.float32), rtol=1e-7)
    assert list(back[f"status_{tag}"].values) == list(ds[f"status_{tag}"].values)
    assert np.array_equal(back[f"length_{tag}"].values, ds[f"length_{tag}"].values)
    assert back.attrs["spec_hash"] == "x"
    # a broken schema is named precisely
    bad = ds.drop_vars(f"volume_zp_{tag}")
    assert any(f"volume_zp_{tag}" in m for m in store.validate(bad))


def test_a_dying_worker_is_replaced_and_its_sample_retried(tmp_path, loopback_cluster):
    """Kill the worker process mid-campaign: its nanny restarts it, the lost task is
    retried, and every sample ends up present exactly once."""
    import threading

    from distributed import Client

    addr = loopback_cluster
    spec = spec_mod.load(write_spec(tmp_path, samples=4))
    out = tmp_path / "out"
    result = {}
    with Client(addr, timeout=60, set_as_default=False) as c:
        th = threading.Thread(target=lambda: result.setdefault("path", campaign.generate(spec, out, scheduler=addr)),
                              daemon=True)
        th.start()
        t0 = time.time()
        while time.time() - t0 < 120 and len(list((out / "parts").glob("*.nc"))) < 1:
            time.sleep(0.2)
        for pid in c.run(os.getpid).values():
            os.kill(pid, signal.SIGKILL)
        th.join(300)
    assert not th.is_alive(), "the campaign did not finish within 300 s of the kill"
    ds = store.open_campaign(result["path"])
    tag = "compression_" + spec.protocols[0].label
    assert list(ds[f"status_{tag}"].values) == ["ok"] * 4
    assert len(list((out / "parts").glob("*.nc"))) == 4


def test_substepped_reference_spec_uses_the_accurate_integration():
    """The substepped reference campaign is generated with solver.ACCURATE, which the
    verification's second time study checks."""
    from pathlib import Path
    from oomech.fom.solver import ACCURATE
    s = spec_mod.load(Path(__file__).parents[1] / "datasets" / "reference" / "substepped" / "spec.toml")
    assert dict(s.solver) == ACCURATE
    assert s.hash != spec_mod.load(Path(__file__).parents[1] / "datasets" / "reference" / "spec.toml").hash


def test_compare_campaigns_measures_a_known_difference(toy_campaign, tmp_path):
    """Against itself every difference is zero; a force raised by 2 % of its peak on one
    sample and a ZP volume shifted by 0.5 pp come back as exactly that; other designs are
    refused."""
    from conftest import make_toy_campaign
    from oomech.datasets import compare
    a = store.open_campaign(toy_campaign)
    same = compare.compare(a, a)
    tag = "compression_relaxation"
    assert np.nanmax(same[f"force_error_max_{tag}"].values) == 0.0
    b = a.copy(deep=True)
    F = b[f"force_{tag}"].values
    b[f"force_{tag}"].values[3] = F[3] + 0.02 * np.nanmax(np.abs(F[3]))
    b[f"volume_zp_{tag}"].values[3] += 0.005
    d = compare.compare(b, a)          # curves are stored as float32: agreement to ~1e-6
    assert d[f"force_error_max_{tag}"].values[3] == pytest.approx(0.02, rel=1e-5)
    assert d[f"volume_zp_error_max_{tag}"].values[3] == pytest.approx(0.5, rel=1e-4)
    assert np.nanmax(np.delete(d[f"force_error_max_{tag}"].values, 3)) == 0.0
    s = compare.summary(d)[tag]
    assert s["samples"] == a.sizes["sample"] and s["force_error_max_max"] == pytest.approx(0.02, rel=1e-5)
    other = store.open_campaign(make_toy_campaign(tmp_path / "o", samples=8, D_low=120.0))
    with pytest.raises(InputError, match="different samples"):
        compare.compare(a, other)


def test_campaign_knows_its_solver_table(toy_campaign):
    import json
    a = store.open_campaign(toy_campaign)
    assert store.solver_table(a) == {}
    spec = json.loads(a.attrs["spec"])
    spec["solver"] = [["force_tol", 0.5], ["viscous_substeps", 8]]
    b = a.copy()
    b.attrs["spec"] = json.dumps(spec)
    assert store.solver_table(b) == {"force_tol": 0.5, "viscous_substeps": 8}
    assert "viscous_substeps" in store.info(b)
    assert "FOM steps: adaptive control" in store.info(b)
    spec["steps"] = [["min_points", 64], ["move_first", 0.05]]
    b.attrs["spec"] = json.dumps(spec)
    assert "FOM steps: on a fixed grid {'min_points': 64, 'move_first': 0.05}" in store.info(b)


def test_a_sobol_campaign_grows_keeping_its_samples_and_labels(tmp_path):
    import json
    import shutil

    def sobol(samples, grown=""):
        txt = SPEC.format(samples=samples, extra="").replace('sampler = "lhs"', 'sampler = "sobol"')
        if grown:
            txt = txt.replace("output_rate = 5.0", f"output_rate = 5.0\ngrown_from = {grown}")
        p = tmp_path / f"spec{samples}.toml"
        p.write_text(txt)
        return spec_mod.load(p)

    small, big = sobol(3), sobol(5, "[3]")
    assert "grown_from" not in small.as_dict() and spec_mod.grows_from(big, small.as_dict())
    out = tmp_path / "out"
    ds3 = store.open_campaign(campaign.generate(small, out, workers=1)).load()
    mtime = {p.name: p.stat().st_mtime_ns for p in (out / "parts").iterdir()}
    keep = tmp_path / "committed"                     # what a fresh clone has: the two small files
    keep.mkdir()
    for f in ("campaign.nc", "spec.json"):
        shutil.copy(out / f, keep / f)
    ds5 = store.open_campaign(campaign.generate(big, out, workers=1)).load()
    tag = "compression_" + big.protocols[0].label
    assert list(ds5[f"status_{tag}"].values) == ["ok"] * 5
    after = {p.name: p.stat().st_mtime_ns for p in (out / "parts").iterdir()}
    assert all(after[k] == v for k, v in mtime.items()) and len(after) == 5      # only the 2 new ran
    for v in ("param_c0", "param_D", "split"):
        assert list(ds5[v].values[:3]) == list(ds3[v].values)
    np.testing.assert_array_equal(ds5[f"force_{tag}"].values[:3], ds3[f"force_{tag}"].values)
    assert json.loads((out / "spec.json").read_text())["hash"] == big.hash
    # from the compact files alone: the 3 come back from campaign.nc, 2 are run
    again = store.open_campaign(campaign.generate(big, keep, workers=1)).load()
    np.testing.assert_allclose(again[f"force_{tag}"].values, ds5[f"force_{tag}"].values, rtol=1e-6)
    # anything else than more samples is another campaign
    other = spec_mod.parse({**__import__("tomllib").loads((tmp_path / "spec5.toml").read_text().replace(
        "seed = 2", "seed = 3"))}, tmp_path)
    assert not spec_mod.grows_from(other, small.as_dict())
    with pytest.raises(InputError, match="different campaign"):
        campaign.generate(sobol(4), out, workers=1)                 # more samples without grown_from
    bad = SPEC.format(samples=5, extra="").replace("output_rate = 5.0", "output_rate = 5.0\ngrown_from = [3]")
    (tmp_path / "lhs.toml").write_text(bad)
    with pytest.raises(InputError, match="campaign.grown_from"):
        spec_mod.load(tmp_path / "lhs.toml")


def test_the_1024_sample_gridded_campaign_grows_the_gridded_one():
    """datasets/reference/gridded_1024 is the gridded reference campaign grown by 640
    samples: the generator accepts it on the gridded run directory, its first 384 samples
    and labels are the gridded ones, and the curves its committed (partial) file holds for
    them are the gridded file's, bit for bit."""
    from pathlib import Path
    root = Path(__file__).parents[1] / "datasets" / "reference"
    g = spec_mod.load(root / "gridded" / "spec.toml")
    big = spec_mod.load(root / "gridded_1024" / "spec.toml")
    assert big.samples == 1024 and big.grown_from == (384,) and spec_mod.grows_from(big, g.as_dict())
    dg, db = sampling.design(g), sampling.design(big)
    for k in dg:
        np.testing.assert_array_equal(db[k][:384], dg[k], err_msg=k)
    split = sampling.split(big.samples, big.split, big.seed, big.grown_from)
    assert list(split[:384]) == list(sampling.split(g.samples, g.split, g.seed))
    f = root / "gridded_1024" / "run" / "campaign.nc"
    if not f.exists():
        pytest.skip("the grown campaign has no assembled file yet")
    ds, d0 = store.open_campaign(f), store.open_campaign(root / "gridded" / "run" / "campaign.nc")
    assert ds.attrs["spec_hash"] == big.hash and ds.sizes["sample"] == 1024
    assert list(ds["split"].values) == list(split)
    for tag in ("compression_relaxation", "indentation_cyclic"):
        st = ds[f"status_{tag}"].values
        assert set(st) <= {"ok", "failed", "missing"} and list(st[:384]) == list(d0[f"status_{tag}"].values)
        np.testing.assert_array_equal(ds[f"force_{tag}"].values[:384], d0[f"force_{tag}"].values)
        np.testing.assert_array_equal(ds[f"volume_zp_{tag}"].values[:384], d0[f"volume_zp_{tag}"].values)


def test_split_of_a_grown_campaign_keeps_the_first_block():
    a = sampling.split(384, (0.8, 0.1, 0.1), 5)
    b = sampling.split(512, (0.8, 0.1, 0.1), 5, blocks=(384,))
    assert list(b[:384]) == list(a) and sorted(set(b[384:])) == ["test", "train", "validation"]
    assert list(sampling.split(384, (0.8, 0.1, 0.1), 5, blocks=())) == list(a)


def test_steps_table_is_validated_and_absent_keeps_the_hash(tmp_path):
    plain = spec_mod.load(write_spec(tmp_path))
    assert plain.steps == () and "steps" not in plain.as_dict()
    assert plain.step_times(plain.protocols[0], plain.protocols[0].build(140.0)) is None
    s2 = spec_mod.load(write_spec(tmp_path, extra="[steps]\nmin_points = 32\nhold_first = 0.025"))
    assert dict(s2.steps) == {"min_points": 32, "hold_first": 0.025} and s2.hash != plain.hash
    prot = s2.protocols[0].build(140.0)
    t = s2.step_times(s2.protocols[0], prot)
    ramp = 0.15 * 140.0 / 20.0
    # 32 equal steps on the ramp, then the hold graded from 0.025 s in the output grid's 60 steps
    assert t.size == 32 + 60 + 1 and t[32] == pytest.approx(ramp) and t[-1] == pytest.approx(prot.duration)
    assert t[33] - t[32] == pytest.approx(0.025) and np.all(np.diff(t) > 0)
    ends = spec_mod.load(write_spec(tmp_path, extra="[steps]\nmin_points = 32\nmove_last = 0.01\nlast_growth = 1.2"))
    te = ends.step_times(ends.protocols[0], prot)
    h = np.diff(te[:33])            # the ramp's intervals, graded down towards its end by 1.2
    assert te.size == t.size and h[-2] / h[-1] == pytest.approx(1.2) and h[-1] < 0.3 * h[0]
    for bad, msg in (("min_points = 0", r"steps\.min_points.*\[1, 100000\]"), ("rate = -1.0", r"steps\.rate.*\(0, 100\]"),
                     ("hold_first = true", r"steps\.hold_first"), ("dt = 0.1", r"steps\.dt.*unknown key"),
                     ("slow_rate = 0.005", r"steps\.slow_points.*required with slow_rate"),
                     ("slow_points = 120", r"steps\.slow_rate.*required with slow_points"),
                     ("slow_rate = 0.005\nslow_points = 0", r"steps\.slow_points.*\[1, 100000\]"),
                     ("move_last = 0.0", r"steps\.move_last.*\(0, 1000\]"),
                     ("last_growth = 0.5", r"steps\.last_growth.*\(1, 10\]")):
        with pytest.raises(InputError, match=msg):
            spec_mod.load(write_spec(tmp_path, extra=f"[steps]\n{bad}"))


def test_on_a_step_grid_the_curves_are_smooth_in_the_parameters(tmp_path):
    """With a [steps] grid the FOM steps on times fixed relative to the protocol for every
    sample; the curves are then a smooth function of the parameters: the second difference
    over c0 * (1 - h, 1, 1 + h) is O(h^2), a small fraction of the first difference.
    (The adaptive control gives no such guarantee: its step sequence can move with the
    parameters, see benchmarks/step_jitter.py.)"""
    import dataclasses
    import xarray as xr
    s = spec_mod.load(write_spec(tmp_path, samples=1, extra="[steps]\nmin_points = 24\nhold_points = 12"))
    task = campaign.tasks(s)[0]
    base = dict(task.values)
    h = 2e-3
    out = []
    for f in (1.0 - h, 1.0, 1.0 + h):
        d = tmp_path / f"parts_{f}"
        d.mkdir()
        t = dataclasses.replace(task, values=tuple(sorted((base | {"c0": base["c0"] * f}).items())))
        assert campaign.run_task(t, s, str(d))["status"] == "ok"
        with xr.open_dataset(next(d.glob("*.nc"))) as p:
            p.load()
        assert p.attrs["steps"] == 24 + 12 + 1                   # the step grid, not the output grid
        out.append(p)
    F = [p.force.values for p in out]
    Z = [p.volume_zp.values for p in out]
    for Y in (F, Z):
        first = np.abs(Y[2] - Y[0]).max()
        second = np.abs(Y[2] - 2 * Y[1] + Y[0]).max()
        assert first > 0 and second < 0.02 * first, (first, second)


def test_gridded_reference_spec_is_the_substepped_one_on_a_step_grid():
    """The gridded reference campaign: the same samples, box, grid and solver table as the
    substepped one, with the FOM's steps on the fixed grid of [steps]."""
    from pathlib import Path
    root = Path(__file__).parents[1] / "datasets" / "reference"
    g = spec_mod.load(root / "gridded" / "spec.toml")
    s = spec_mod.load(root / "substepped" / "spec.toml")
    assert dict(g.steps)["move_first"] == 0.05 and s.steps == ()
    same = {k: v for k, v in g.as_dict().items() if k not in ("name", "steps")}
    assert same == {k: v for k, v in s.as_dict().items() if k != "name"}
    for ps in g.protocols:             # a grid of about the adaptive control's step count
        assert 120 <= g.step_times(ps, ps.build(g.reference_D)).size <= 160


def test_default_mesh_fields_spec_is_the_coarse_one_on_the_default_mesh():
    """The ROM's speed vs mesh size compares the same samples: the default-mesh fields
    campaign differs from the coarse one in its mesh (and name) only, and its committed
    curves belong to it."""
    from pathlib import Path

    from oomech.datasets import store
    root = Path(__file__).parents[1] / "datasets" / "reference" / "substepped"
    d = spec_mod.load(root / "fields_default.toml")
    c = spec_mod.load(root / "fields.toml")
    assert d.mesh == "default" and c.mesh == "coarse"
    assert {k: v for k, v in d.as_dict().items() if k not in ("name", "mesh")} == \
        {k: v for k, v in c.as_dict().items() if k not in ("name", "mesh")}
    ds = store.open_campaign(root / "fields_default" / "campaign.nc")
    assert ds.attrs["spec_hash"] == d.hash
    assert set(ds["status_compression_relaxation"].values) == {"ok"}


@pytest.mark.parametrize("campaign_dir", ["", "gridded"])
def test_a_committed_reference_sample_regenerates(tmp_path, campaign_dir):
    """'Regenerating it reproduces it': sample 0 of a committed reference campaign (the
    default one and the gridded one), compression relaxation, rerun from its spec, gives the
    committed curves to the campaign's float32 storage. On the fixed step grid nothing the
    solver decides depends on round-off; on the default campaign's adaptive steps a step
    choice could flip with the last bit on another BLAS or CPU, which this test would catch."""
    from pathlib import Path
    import xarray as xr
    root = Path(__file__).parents[1] / "datasets" / "reference" / campaign_dir
    s = spec_mod.load(root / "spec.toml")
    ds = store.open_campaign(root / "run" / "campaign.nc")
    assert ds.attrs["spec_hash"] == s.hash
    task = next(t for t in campaign.tasks(s) if t.sample == 0 and t.case == "compression"
                and s.protocols[t.protocol].kind == "relaxation")
    tag = f"compression_{s.protocols[task.protocol].label}"
    assert str(ds[f"status_{tag}"].values[0]) == "ok"
    # the committed campaigns are FOM revision 1, whose Newton iteration stopped at 1e-9
    # (revision 2: 1e-6, oomech.tolerances.newton_rtol) and whose solver defaults were
    # solver_table.FAST (revision 3 changed them); at those settings they regenerate
    import dataclasses

    from oomech.fom.solver_table import FAST
    assert int(ds.attrs.get("fom_revision", 1)) == 1
    then = dataclasses.replace(s, solver=tuple(sorted((FAST | dict(s.solver)).items())))
    with tolerances.override(newton_rtol=1e-9):
        assert campaign.run_task(task, then, str(tmp_path))["status"] == "ok"
    part = xr.open_dataset(next(tmp_path.glob("*.nc")))
    n = int(ds[f"length_{tag}"].values[0])
    assert part.sizes["time"] == n
    for q in ("force", "volume_zp", "volume_op"):
        ref = ds[f"{q}_{tag}"]
        assert ref.dtype == np.float32          # the campaign stores curves in float32
        # so they agree to its rounding: two units in the last place of float32
        np.testing.assert_allclose(part[q].values, ref.values[0, :n], rtol=2.0 ** -22, atol=0, err_msg=q)


def test_atomic_writes_leave_no_temporary_and_the_usual_permissions(tmp_path):
    """Results are renamed into place: a failing writer leaves neither the target nor a
    temporary behind, and a finished file has the mode a plain open() gives under the
    umask (not mkstemp's owner-only 0600)."""
    import xarray as xr

    from oomech import io
    old = os.umask(0o027)
    try:
        io.write_json({"a": 1}, tmp_path / "r.json")
        io.write_netcdf(xr.Dataset({"x": ("t", np.arange(3.0), {"units": "1"})}), tmp_path / "r.nc")
        with pytest.raises(ValueError, match="units"):
            io.write_netcdf(xr.Dataset({"y": ("t", np.arange(3.0))}), tmp_path / "bad.nc")
        with pytest.raises(TypeError):
            io.write_json({"a": object()}, tmp_path / "bad.json")
    finally:
        os.umask(old)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json", "r.nc"]
    for name in ("r.json", "r.nc"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o640, name


def test_netcdf_writes_ignore_the_process_dask_scheduler(tmp_path):
    """A process whose dask config names the distributed scheduler with no client alive
    (what a finished or crashed campaign, or a notebook, can leave behind) still writes
    netCDF, lazy (dask-backed) variables included, and the file reads back equal."""
    dask = pytest.importorskip("dask")
    pytest.importorskip("distributed")
    import dask.array as da
    import xarray as xr

    from oomech import io
    ds = xr.Dataset({"x": ("t", da.from_array(np.arange(6.0), chunks=2), {"units": "1"}),
                     "y": ("t", np.linspace(0, 1, 6), {"units": "s"})})
    with dask.config.set(scheduler="dask.distributed"):
        with pytest.raises((RuntimeError, ValueError)):       # the state is really set
            da.ones(3, chunks=1).sum().compute()
        io.write_netcdf(ds, tmp_path / "r.nc")
    with xr.open_dataset(tmp_path / "r.nc") as back:
        np.testing.assert_array_equal(back.x.values, np.arange(6.0))
        np.testing.assert_array_equal(back.y.values, ds.y.values)
