"""The main job end to end on the smoke preset (committed campaign and surrogate), the
skip-if-unchanged rule, and the report rendering in headless Chromium."""
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SUR = ROOT / "datasets" / "reference" / "surrogate.npz"


@pytest.mark.slow
@pytest.mark.skipif(not SUR.exists(), reason="the reference surrogate is not committed yet")
def test_smoke_pipeline_runs_reruns_nothing_and_renders(tmp_path):
    from oomech import pipeline
    path, state = pipeline.run("smoke", tmp_path / "p")
    for stage in ("dataset", "surrogate", "screen", "synth", "calibrate", "validate", "fields"):
        assert "key" in state[stage], stage
    assert state["surrogate"]["reused"], "the committed surrogate should match the committed campaign"
    rows = state["calibrate"]["table"]["rows"]
    assert rows[0]["fom.r2_force"] > 0.95
    assert state["speed"]["speedup"] > 100
    # on synthetic data every protocol also shows the FOM at the truth; on the fitted one the
    # calibrated parameters fit the data at least as well as the truth does (it is one of
    # the candidates the search had)
    v = state["validate"]["protocols"]
    assert all("r2_force" in e["truth"] for e in v.values()), v
    assert v["compression_relaxation"]["fom"]["r2_force"] >= v["compression_relaxation"]["truth"]["r2_force"]
    metrics = json.loads((tmp_path / "p" / "report.json").read_text())
    assert metrics["calibration.fom_r2_force"] == rows[0]["fom.r2_force"]
    # a rerun with nothing changed skips every stage
    t0 = {k: v.get("seconds") for k, v in state.items() if isinstance(v, dict) and "key" in v}
    _, again = pipeline.run("smoke", tmp_path / "p")
    assert {k: again[k].get("seconds") for k in t0} == t0
    if shutil.which("chromium"):
        out = subprocess.run(["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=5000",
                              "--dump-dom", path.resolve().as_uri()], capture_output=True, text=True, timeout=120)
        total = int(re.search(r'data-images-total="(\d+)"', out.stdout).group(1))
        loaded = int(re.search(r'data-images-loaded="(\d+)"', out.stdout).group(1))
        assert total >= 4 and loaded == total          # screening, fit, validation, J (+ learning, gap)


def test_the_accurate_preset_runs_on_the_accurate_fom(tmp_path):
    """The accurate preset: the gridded campaign, whose solver table (the accurate time
    integration) the synthetic data, the verification and the speed run inherit through the
    surrogate stage; a committed model there is reused only if it was trained on that file,
    and has the hidden layers and the learned time warps the stage would give a fresh one."""
    from oomech import pipeline
    from oomech.datasets import store
    from oomech.fom.solver_table import ACCURATE
    p = pipeline.PRESETS["accurate"]
    ds = store.open_campaign(pipeline.data_root() / p.campaign)
    assert store.solver_table(ds) == ACCURATE
    assert not p.rom and not p.generate
    model = pipeline.data_root() / p.surrogate
    if model.exists():
        from oomech.surrogate import modelfile
        m = modelfile.load(model)
        assert m.meta["campaign_sha"] == pipeline.sha256_file(pipeline.data_root() / p.campaign)
        assert m.meta["fom"]["solver"] == ACCURATE
        # the reused model has the architecture the stage would train
        assert tuple(int(W.shape[2]) for W, _ in m.ensemble.layers[:-1]) == p.hidden
        assert p.warp_knots == 8 and m.warp_knots == p.warp_knots
        # the staged recipe: the first training, then each continued stage
        assert p.later_epochs and p.later_stages == 2
        assert pipeline._stage_epochs(m.meta) == [p.epochs] + [p.later_epochs] * p.later_stages
        # and the stage does reuse it (a fresh training here would take a quarter of an hour)
        r = pipeline.Runner(p, tmp_path / "p")
        info = r.surrogate(r.dataset())
        assert info["reused"] == str(model)
        # the relaxations' ZP curves warped whole, the cycles' as a residual
        assert [m.blocks[b] for b, _ in m.warp_layout] == [("compression_relaxation", "volume_zp"),
                                                            ("compression_cyclic", "volume_zp"),
                                                            ("indentation_relaxation", "volume_zp"),
                                                            ("indentation_cyclic", "volume_zp")]
        assert [m.blocks[b] for b, _ in m.residual_layout] == [("compression_cyclic", "volume_zp"),
                                                                ("indentation_cyclic", "volume_zp")]
        assert m.smooth_modes == 8


def test_surrogate_stage_trains_in_two_stages_with_warps_added_later(tmp_path, toy_campaign):
    """A preset with later stages: the first training warps the relaxations' ZP curves,
    the second continues from it with the cycle's warp added, the third from that; a
    committed model is reused only if it is such a continuation."""
    import dataclasses

    from oomech import pipeline
    p = dataclasses.replace(pipeline.PRESETS["smoke"], name="two-stage", surrogate="no/such/model.npz", members=2,
                            epochs=3, hidden=(8, 8), warp_knots=2, later_epochs=2, warp_later=("volume_zp",),
                            later_stages=2)
    r = pipeline.Runner(p, tmp_path / "p")
    info = r.surrogate({"key": "toy", "sha": pipeline.sha256_file(toy_campaign), "campaign": str(toy_campaign)})
    assert not info["reused"]
    from oomech.surrogate import modelfile
    m = modelfile.load(info["model"])
    assert pipeline._warped_blocks(m) == {("compression_relaxation", "volume_zp"), ("compression_cyclic", "volume_zp")}
    epochs = pipeline._stage_epochs(m.meta)
    assert len(epochs) == 3 and epochs[0] <= 3 and max(epochs[1:]) <= 2
    first = m.meta["start"]["start"]
    assert first["config"]["warp_quantities"] == list(pipeline._warp_stages(p)[0])
    assert m.meta["start"]["config"]["warp_quantities"] == list(pipeline._warp_stages(p)[-1])


def test_surrogate_stage_warps_residually_in_every_stage_and_reuses_only_such_a_model(tmp_path, toy_campaign):
    """A preset with a residual warp trains it from the first stage on and keeps it in the
    later one; its model is reused by that preset and not by one without the residual warp."""
    import dataclasses

    from oomech import pipeline
    from oomech.surrogate import modelfile
    p = dataclasses.replace(pipeline.PRESETS["smoke"], name="residual", surrogate="no/such/model.npz", members=2,
                            epochs=3, hidden=(8, 8), warp_knots=2, later_epochs=2,
                            residual_warp=("compression_cyclic/volume_zp",))
    ds = {"key": "toy", "sha": pipeline.sha256_file(toy_campaign), "campaign": str(toy_campaign)}
    info = pipeline.Runner(p, tmp_path / "p").surrogate(ds)
    m = modelfile.load(info["model"])
    assert pipeline._warped_blocks(m, residual=True) == {("compression_cyclic", "volume_zp")}
    assert pipeline._warped_blocks(m) == {("compression_relaxation", "volume_zp"), ("compression_cyclic", "volume_zp")}
    assert m.meta["start"]["config"]["residual_warp_quantities"] == list(p.residual_warp)
    assert m.meta["config"]["residual_warp_quantities"] == list(p.residual_warp)
    committed = dataclasses.replace(p, surrogate=info["model"])
    assert pipeline.Runner(committed, tmp_path / "q").surrogate(ds)["reused"] == info["model"]
    plain = dataclasses.replace(committed, residual_warp=())
    assert not pipeline.Runner(plain, tmp_path / "r").surrogate(ds)["reused"]


def test_synth_stage_measures_with_the_surrogates_fom(tmp_path, monkeypatch):
    """The synth stage passes the surrogate's solver table to the virtual experiment and
    keys on it, so data made on one FOM is never reused for another."""
    from oomech import pipeline
    from oomech.datasets import synth
    seen = []

    def fake_generate(spec, truth=None, **kw):
        seen.append(spec.solver)
        import xarray as xr
        return xr.Dataset(attrs={"kind": "measurement"}), {}
    monkeypatch.setattr(synth, "generate", fake_generate)
    p = pipeline.PRESETS["smoke"]
    r = pipeline.Runner(p, tmp_path)
    a = r.synth({"solver": {}})
    b = r.synth({"solver": {"viscous_substeps": 8, "force_tol": 0.5}})
    n = 1 + len(p.validation)                     # data sets per synth stage
    assert seen == [()] * n + [(("force_tol", 0.5), ("viscous_substeps", 8))] * n
    assert a["key"] != b["key"]


def test_presets_read_their_data_from_the_data_root_and_ship_it(tmp_path, monkeypatch):
    """Every file a preset reads lies below the data root and is package data of
    oomech.datasets (so ``pip install .`` carries it); OOMECH_DATA moves the root."""
    import tomllib
    from pathlib import Path

    from oomech import pipeline
    root = Path(__file__).resolve().parent.parent
    shipped = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["oomech.datasets"]
    needed = {pipeline.ROM_FILE} | {p.campaign for p in pipeline.PRESETS.values()} | {p.surrogate for p in pipeline.PRESETS.values()}
    for rel in needed:
        assert rel.startswith("datasets/") and rel[len("datasets/"):] in shipped, rel
        assert (pipeline.data_root() / rel).is_file(), rel
    monkeypatch.setenv(pipeline.DATA_ENV, str(tmp_path))
    assert pipeline.data_root() == tmp_path.resolve()
