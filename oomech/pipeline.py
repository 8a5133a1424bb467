"""The main job: dataset -> surrogate -> screening -> synthetic measurement -> calibration
-> FOM verification -> validation predictions -> report.

Every stage writes into its own folder under ``--out`` and records a key (a hash of its
settings and of its inputs' keys) in ``pipeline.json``; a rerun skips a stage whose key
is unchanged and whose outputs exist, so a change anywhere reruns exactly what depends
on it. ``--stage NAME`` reruns one stage alone (its inputs must exist). Stages not
built yet in this version (ROM, discrepancy) are reported as such, never faked.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import time
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from oomech import datasets, io
from oomech.api import simulate
from oomech.calibration import models, screening, targets, validation, workflow
from oomech.calibration import objective as objective_mod
from oomech.calibration import targets as T
from oomech.datasets import campaign, store, synth
from oomech.datasets import spec as spec_mod
from oomech.discrepancy import workflow as discrepancy_workflow
from oomech.errors import InputError
from oomech.fom import mesh as mesh_mod
from oomech.fom import postprocess, spaces
from oomech.fom.parameters import Parameters
from oomech.fom.simulate import simulate as fom_simulate
from oomech.fom.solver_table import FAST
from oomech.io import save_figure
from oomech.progress import Progress
from oomech.reports import calibration as rep
from oomech.reports import discrepancy as discrepancy_report
from oomech.reports import html, learning
from oomech.reports.fields import j_figure
from oomech.rom import modelfile as rom_file
from oomech.surrogate import curves, network, train, warp
from oomech.surrogate import modelfile as surrogate_file
from oomech.surrogate.model import fom_solver

log = logging.getLogger(__name__)
#: environment variable naming another folder that holds ``datasets/reference/...``
DATA_ENV = "OOMECH_DATA"


def data_root() -> Path:
    """The folder the presets' committed campaigns and models are read from: ``$OOMECH_DATA``
    when set, else the folder above the installed ``oomech.datasets`` package (the checkout
    in an editable install; the installed ``oomech`` package, whose data they are, otherwise)."""
    env = os.environ.get(DATA_ENV)
    return Path(env).expanduser().resolve() if env else Path(datasets.__file__).resolve().parent.parent


def _data(rel: str) -> Path:
    """A preset's path below the data root, with the same layout in a checkout and installed."""
    return data_root() / rel


STAGES = ("dataset", "rom", "surrogate", "screen", "synth", "calibrate", "validate", "fields", "discrepancy", "report")

# the truth of the synthetic experiment: inside the reference box, not Table 1
TRUTH = {"c0": 2.0e4, "c_f": 140.0, "c_fd": 110.0, "nu": 2.6e6, "k_ref": 8.0e-13, "beta": -150.0}


@dataclasses.dataclass(frozen=True)
class Preset:
    name: str
    campaign: str                 # committed campaign to reuse, or a spec to generate
    generate: bool
    surrogate: str                # committed model to reuse when it matches the campaign
    members: int
    epochs: int
    fit_specimens: int
    validation_specimens: int
    mesh: str
    screen_n: int
    validation: tuple = (("compression", "cyclic"), ("indentation", "relaxation"), ("indentation", "cyclic"))
    discrepancy: bool = True
    #: the committed POD ROM's curves beside the others (it emulates the default FOM)
    rom: bool = True
    #: hidden layer widths of a surrogate trained here (None: network.TrainConfig's)
    hidden: tuple | None = None
    #: learned time warps of a surrogate trained here (pieces per protocol segment, 0: none;
    #: the blocks are train.TrainOptions' default, the relaxations' ZP curves)
    warp_knots: int = 0
    #: a second training stage that continues from the first (train.train(start=)): at
    #: most this many epochs (0: none), from this learning rate decaying 100-fold, with
    #: these blocks' warps added (the cycles' ZP kinks fit better warped this way than
    #: warped from the start, benchmarks/warped_block_*_warm*.json)
    later_epochs: int = 0
    later_lr: float = 1e-3
    warp_later: tuple = ()
    #: how many such stages follow one another, each a warm restart from ``later_lr``
    #: (the later blocks' warps are added in the first; benchmarks/surrogate_splits_gridded.json)
    later_stages: int = 1
    #: blocks warped as a residual in every stage (train.TrainOptions.residual_warp_quantities)
    residual_warp: tuple = ()
    #: base samples of the Sobol screening beside the Morris one (a power of two)
    sobol_n: int = 256


PRESETS = {
    "quick": Preset("quick", "datasets/reference/run/campaign.nc", False, "datasets/reference/surrogate.npz",
                    5, 4000, 3, 1, "coarse", 100),
    "paper": Preset("paper", "datasets/reference/spec.toml", True, "datasets/reference/surrogate.npz",
                    5, 8000, 7, 7, "coarse", 400),
    # the smallest end-to-end run, for the tests: one specimen, one validation protocol
    "smoke": Preset("smoke", "datasets/reference/run/campaign.nc", False, "datasets/reference/surrogate.npz",
                    5, 4000, 1, 1, "coarse", 20, (("indentation", "relaxation"),), False, sobol_n=64),
    # the same path on the accurate time integration: the gridded reference campaign and its
    # surrogate; the synthetic data and every FOM run take the campaign's solver table. The
    # relaxations' ZP curves warped whole, the cycles' as a residual (16 of 76 held-out
    # samples above 0.3 pp against 21 without, benchmarks/surrogate_splits_rwarp8.json)
    "accurate": Preset("accurate", "datasets/reference/gridded/run/campaign.nc", False,
                       "datasets/reference/gridded/surrogate_rwarp8.npz", 5, 6000, 3, 1, "coarse", 100,
                       discrepancy=False, rom=False, hidden=(256, 256, 256, 256, 256), warp_knots=8,
                       later_epochs=3000, later_stages=2,
                       residual_warp=("compression_cyclic/volume_zp", "indentation_cyclic/volume_zp")),
}


def _warp_stages(p: Preset) -> tuple:
    """The warp selections of the surrogate's training stages: TrainOptions' default, then
    (with ``warp_later``) that plus the later blocks."""
    first = tuple(train.TrainOptions().warp_quantities)
    return (first,) if not p.warp_later else (first, first + tuple(q for q in p.warp_later if q not in first))


def _stage_epochs(meta) -> list:
    """Epochs of each training stage of a model, first to last (its meta's ``start`` chain)."""
    out, m = [], meta
    while m:
        out.append(m.get("epochs"))
        m = m.get("start")
    return out[::-1]


def _warped_blocks(model, selection=None, residual=False) -> set:
    """The blocks ``model`` warps (with ``residual``: those it warps as a residual), or
    (with ``selection``) those the selection would warp."""
    if selection is None:
        return {model.blocks[b] for b, _ in (model.residual_layout if residual else model.warp_layout)}
    return {blk for blk in model.blocks if warp.selects(selection, *blk)}


def _solver_of(s_info) -> dict:
    """The FOM solver table of the surrogate stage's campaign ({}: the defaults): the data,
    the verification and every FOM run of the pipeline use it."""
    return dict((s_info or {}).get("solver") or {})


def _fom_solver(s_info) -> dict | None:
    """:func:`_solver_of` as ``simulate`` and the workflows take it (None: the defaults)."""
    return _solver_of(s_info) or None


def sha256_file(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:16]


def _key(*parts) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


class Runner:
    def __init__(self, preset: Preset, out, workers: int = 2):
        self.p = preset
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.bar = None                 # a oomech.progress.Progress over STAGES, while running
        self.state_file = self.out / "pipeline.json"
        self.state = json.loads(self.state_file.read_text()) if self.state_file.exists() else {}
        self.workers = workers
        self.timing = {}

    def _save(self):
        io.write_json(self.state, self.state_file)

    def stage(self, name, key, fn, outputs, force=False):
        d = self.out / name
        have = all((d / o).exists() for o in outputs)
        old = self.state.get(name, {})
        if not force and old.get("key") == key and have:
            log.info("[%s] up to date, skipped", name)
            return old
        log.info("[%s] running", name)
        d.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        info = fn(d) or {}
        info = {"key": key, "seconds": time.perf_counter() - t0, **info}
        self.state[name] = info
        self._save()
        log.info("[%s] done in %.1f s", name, info["seconds"])
        if self.bar is not None:
            self.bar.update(STAGES.index(name) + 1, f"{name} done in {info['seconds']:.0f} s")
        return info

    # ---------------------------------------------------------------- stages
    def dataset(self, force=False):
        p = self.p
        if p.generate:
            spec = spec_mod.load(_data(p.campaign))

            def run(d):
                # generated into the run's own folder, never into the source tree or the package
                path = campaign.generate(spec, self.out / "campaign", workers=self.workers)
                return {"campaign": str(path), "sha": sha256_file(path), "solver": dict(spec.solver)}
            return self.stage("dataset", _key("generate", spec.hash), run, [], force)
        path = _data(p.campaign)

        def reuse(d):
            ds = store.open_campaign(path)
            cs = curves.from_campaign(ds)
            if int((cs.split == "train").sum()) < 20:
                raise InputError("campaign", f"{path} has only {int((cs.split == 'train').sum())} usable training samples")
            return {"campaign": str(path), "sha": sha256_file(path), "usable_samples": int(cs.n),
                    "solver": store.fom_solver(ds)}
        if not path.exists():
            raise InputError("campaign", f"{path} not found; run the 'paper' preset or 'oomech dataset generate'")
        return self.stage("dataset", _key("reuse", sha256_file(path)), reuse, [], force)

    def surrogate(self, ds_info, force=False):
        p = self.p
        committed = _data(p.surrogate)

        def run(d):
            target = d / "surrogate.npz"
            if committed.exists():
                m = surrogate_file.load(committed)
                same = (m.meta.get("campaign_sha") == ds_info["sha"] and m.warp_knots == p.warp_knots
                        and _warped_blocks(m) == _warped_blocks(m, _warp_stages(p)[-1] + p.residual_warp
                                                                if p.warp_knots else ())
                        and _warped_blocks(m, residual=True) == _warped_blocks(m, p.residual_warp if p.warp_knots else ())
                        and len(_stage_epochs(m.meta)) == 1 + (p.later_stages if p.later_epochs else 0)
                        and (p.hidden is None or tuple(int(W.shape[2]) for W, _ in m.ensemble.layers[:-1]) == p.hidden))
                if same:
                    target.write_bytes(committed.read_bytes())
                    return {"model": str(target), "reused": str(committed), "test": m.meta.get("test", {}),
                            "solver": fom_solver(m.meta) if "fom" in m.meta else ds_info.get("solver", {})}
            cs = curves.from_campaign(store.open_campaign(ds_info["campaign"]))
            width = {} if p.hidden is None else {"hidden": tuple(p.hidden)}
            cfg = network.TrainConfig(members=p.members, max_epochs=p.epochs, **width)
            stages = _warp_stages(p)
            res = {"residual_warp_quantities": tuple(p.residual_warp)}
            tr = train.train(cs, train.TrainOptions(config=cfg, warp_knots=p.warp_knots, warp_quantities=stages[0],
                                                    **res))
            later = dataclasses.replace(cfg, lr=p.later_lr, lr_final=p.later_lr / 100.0, max_epochs=p.later_epochs)
            for _ in range(p.later_stages if p.later_epochs else 0):
                tr = train.train(cs, train.TrainOptions(config=later, warp_knots=p.warp_knots,
                                                        warp_quantities=stages[-1], **res), start=tr.model)
            model = dataclasses.replace(tr.model, meta=tr.model.meta | {"campaign_sha": ds_info["sha"]})
            surrogate_file.save(model, target)
            lc = learning.learning_dataset(tr.result)
            io.write_netcdf(lc, d / "learning.nc")
            learning.learning_figure(lc, d / "learning.png")
            return {"model": str(target), "reused": "", "test": tr.test, "solver": ds_info.get("solver", {})}
        extra = ([] if p.hidden is None else [list(p.hidden)]) + ([p.warp_knots] if p.warp_knots else []) \
            + ([list(p.warp_later), p.later_lr, p.later_epochs] if p.later_epochs else []) \
            + ([p.later_stages] if p.later_epochs and p.later_stages != 1 else []) \
            + ([list(p.residual_warp)] if p.residual_warp else [])
        key = _key(ds_info["key"], p.members, p.epochs, *extra)
        return self.stage("surrogate", key, run, ["surrogate.npz"], force)

    def screen(self, s_info, force=False):
        def run(d):
            m = surrogate_file.load(s_info["model"])
            ds = screening.screen(m, "morris", n=self.p.screen_n, seed=0)
            sob = screening.screen(m, "sobol", n=self.p.sobol_n, seed=0)
            io.write_netcdf(ds, d / "screening.nc")
            io.write_netcdf(sob, d / "screening_sobol.nc")
            rep.screening_figure(ds, d / "screening.png", sobol=sob)
            return {"ranking": screening.ranking(ds), "influential": screening.influential(ds),
                    "ranking_sobol": screening.ranking(sob)}
        return self.stage("screen", _key(s_info["key"], self.p.screen_n, self.p.sobol_n), run,
                          ["screening.nc", "screening_sobol.nc"], force)

    def synth(self, s_info=None, force=False):
        """Virtual oocytes at the truth, on the FOM the surrogate emulates (its campaign's
        solver table)."""
        p = self.p
        solver = _solver_of(s_info)
        plan = [("compression", "relaxation", p.fit_specimens, "fit")]
        plan += [(c, pr, p.validation_specimens, "validation") for c, pr in p.validation]

        def run(d):
            files = []
            for i, (case, prot, n, role) in enumerate(plan):
                spec = synth.SynthSpec(n_specimens=n, case=case, protocol=prot, mesh=p.mesh, seed=100 + i,
                                       solver=tuple(sorted(solver.items())))
                meas, record = synth.generate(spec, truth=Parameters(TRUTH))
                f = d / f"{role}_{case}_{prot}.nc"
                io.write_netcdf(meas, f)
                io.write_json(record, d / f"record_{case}_{prot}.json")       # kept apart from the data
                files.append({"file": str(f), "role": role, "case": case, "protocol": prot})
                log.info("[synth] %s %s: %d virtual oocytes", case, prot, n)
            return {"files": files, "truth": TRUTH}
        return self.stage("synth", _key(TRUTH, plan, p.mesh, *([solver] if solver else [])), run,
                          [f"{r}_{c}_{pr}.nc" for c, pr, _, r in plan], force)

    def calibrate(self, s_info, y_info, force=False, sc_info=None):
        """Calibration frees the parameters the screening found influential for at least
        one observable (all box parameters when no screening result is given)."""
        free = tuple((sc_info or {}).get("influential", ())) or None

        def run(d):
            m = surrogate_file.load(s_info["model"])
            fit = [targets.load(f["file"]) for f in y_info["files"] if f["role"] == "fit"]
            # the verifying FOM is the one the surrogate's campaign was generated with
            res = workflow.run(m, fit, free=free, verify="fom", mesh=self.p.mesh, solver=_fom_solver(s_info))
            table = rep.write(res, d)
            return {"values": res.values, "held": res.space.held, "table": table, "timing": res.seconds,
                    "free": list(res.space.free), "free_from": "screening" if free else "all box parameters"}
        return self.stage("calibrate", _key(s_info["key"], y_info["key"], free), run, ["parameters.toml", "fit.png"],
                          force)

    def validate(self, s_info, y_info, c_info, force=False):
        def run(d):
            m = surrogate_file.load(s_info["model"])
            val = [targets.load(f["file"]) for f in y_info["files"] if f["role"] == "validation"]
            fit = [targets.load(f["file"]) for f in y_info["files"] if f["role"] == "fit"]
            space = models.ParameterSpace(m.box, tuple(c_info["values"]), c_info["held"])
            # every protocol side by side (the fitted one included): data, FOM, surrogate, ROM
            pv = validation.predict_protocols(space, space.unit_of(c_info["values"]), fit + val, mesh=self.p.mesh,
                                              surrogate=m, solver=_fom_solver(s_info))
            rom = rom_predictions(c_info["values"], c_info["held"], fit + val) if self.p.rom else {}
            for t in fit + val:
                if t.tag in rom:
                    pv[t.tag]["rom"] = objective_mod.fit_quality([t], [rom[t.tag]])[t.tag]
            truth = y_info.get("truth")
            if truth:        # synthetic data: the FOM at their truth, the floor scatter and noise set
                ts, tu = validation.truth_space(space, truth)
                tv = validation.predict_protocols(ts, tu, fit + val, mesh=self.p.mesh,
                                                  solver=_fom_solver(s_info))
                for k, e in tv.items():
                    pv[k]["truth"], pv[k]["truth_pred"] = e["fom"], e["pred"]
            _validation_figure(fit + val, pv, d / "validation.png", rom)
            role = {t.tag: "fitted" for t in fit} | {t.tag: "predicted" for t in val}
            return {"protocols": {k: {"role": role.get(k, ""), **{kk: vv for kk, vv in v.items() if not kk.endswith("pred")}}
                                  for k, v in pv.items()},
                    "rom_protocols": sorted(rom), "n": int(np.size(val))}
        return self.stage("validate", _key(c_info["key"], "truth"), run, ["validation.png"], force)

    def fields(self, c_info, s_info=None, force=False):
        def run(d):
            vals = dict(c_info["held"]) | dict(c_info["values"])
            cm = mesh_mod.build("compression", mesh_mod.Geometry(), self.p.mesh)
            t0 = time.perf_counter()
            ds = fom_simulate("compression", "relaxation", Parameters(vals), mesh=cm, fields=True,
                          solver=_fom_solver(s_info))
            secs = time.perf_counter() - t0
            S = spaces.build_spaces(cm)
            k = int(np.argmin(np.abs(ds.step_time.values - float(ds.attrs["protocol_times"][1]))))
            x = np.zeros(S.n_dofs)
            x[0:S.n_u:2], x[1:S.n_u:2] = ds.u_r.values[k], ds.u_z.values[k]
            x[S.mu_offset:S.p_offset], x[S.p_offset:] = ds.mu.values[k], ds.p.values[k]
            u = np.column_stack([ds.u_r.values[k], ds.u_z.values[k]])[: cm.n_vertices]
            fig = j_figure(cm.p.T, cm.t.T, u, postprocess.element_J(S, x),
                           f"calibrated parameters, end of ramp (t = {ds.step_time.values[k]:.1f} s)")
            io.save_figure(fig, d / "J.png", dpi=110)
            return {"fom_seconds_relaxation": secs, "peak_force": float(ds.force_step.max())}
        return self.stage("fields", _key(c_info["key"]), run, ["J.png"], force)

    def rom(self):
        return rom_summary()

    def discrepancy(self, y_info, force=False):
        """quick / smoke: a blind case (short protocols, friction hidden in the data);
        paper: the measured protocols of the synth stage."""
        hidden = {"mu_f": 0.3}

        def run(d):
            if self.p.name == "paper":
                tg = [targets.load(f["file"]) for f in y_info["files"]]
                label = "measured protocols"
                solver = ()
            else:
                tg = _blind_demo(d, hidden)
                label = f"blind demo: short protocols, fast integration, hidden effect {hidden}"
                solver = DEMO_SOLVER
            res = discrepancy_workflow.run(tg, discrepancy_workflow.Settings(free=("c0", "k_ref"), workers=self.workers, solver=solver))
            f = discrepancy_report.write(res, d)
            return {"answer": f["answer"], "reason": f["reason"], "gap": f["gap"], "case": label,
                    "fom_runs": f["fom_runs"], "scores": f["scores"], "evidence": f["evidence"],
                    "proposal": f["proposal"]}
        return self.stage("discrepancy", _key(self.p.name, y_info["key"], hidden), run, ["gap.png"], force)

    def speed(self, s_info):
        """FOM vs surrogate on one compression relaxation, measured in this run."""
        m = surrogate_file.load(s_info["model"])
        x = np.array([[float(np.sqrt(lo * hi)) if lg else 0.5 * (lo + hi)
                       for lo, hi, lg in zip(m.box.low, m.box.high, m.box.log)]])
        m.predict(x)
        t0 = time.perf_counter()
        for _ in range(100):
            m.predict(x, check=False)
        sur = (time.perf_counter() - t0) / 100
        t0 = time.perf_counter()
        fom_simulate("compression", "relaxation", None, mesh=self.p.mesh, solver=_fom_solver(s_info))
        fom = time.perf_counter() - t0
        return {"fom_seconds_relaxation": fom, "surrogate_seconds_4_protocols": sur, "speedup": fom / sur,
                "mesh": self.p.mesh, "fom_solver": _solver_of(s_info)}


ROM_FILE = "datasets/reference/rom_compression_relaxation.npz"


def rom_summary(repeats: int = 20) -> dict:
    """The committed POD-regression ROM (compression relaxation): held-out metrics and
    its online time with fields, measured here."""
    path = _data(ROM_FILE)
    if not path.exists():
        return {"status": "no ROM committed (oomech rom build datasets/reference/fields --out ...)"}
    m = rom_file.load(path)
    x = m.box.from_unit(np.zeros((1, len(m.box.names))))
    m.predict(x)
    t0 = time.perf_counter()
    for _ in range(repeats):
        m.predict(x, fields=True)
    secs = (time.perf_counter() - t0) / repeats
    return {"status": "POD regression (RBF), compression relaxation (the intrusive POD-Galerkin ROM is "
                      "measured by a benchmark, not by the pipeline: benchmarks/rom_galerkin.json)",
            "file": ROM_FILE, "modes": m.meta["modes"], "n_train": m.meta["n_train"],
            "test": m.meta.get("metrics", {}).get("test", {}), "seconds_online_with_fields": secs}


#: the blind demo's FOM (data and workflow): the fast integration on the coarse mesh and
#: short protocols, as in tests/test_discrepancy.py's blind cases
DEMO_SOLVER = tuple(sorted(FAST.items()))


def _blind_demo(d, hidden):
    (d / "relax.txt").write_text("0 0\n3 0.4\n9 0.4\n")
    (d / "cycle.txt").write_text("0 0\n4 0.4\n8 0\n")
    plan = [("compression", d / "relax.txt"), ("compression", d / "cycle.txt"), ("indentation", d / "relax.txt")]
    out = []
    for i, (case, prot) in enumerate(plan):
        spec = synth.SynthSpec(n_specimens=1, case=case, protocol=str(prot), mesh="coarse", seed=10 + i, scatter=(),
                               D_sd=0.0, t_zp_sd=0.0, force_noise_uN=0.05, solver=DEMO_SOLVER)
        meas, _ = synth.generate(spec, truth=Parameters({"c0": 2.0e4, "k_ref": 8e-13}),
                                 extra_effect=lambda p: p.replace(**hidden))
        out.append(T.from_measurement(meas))
    return out


def _validation_figure(targets, pv, path, rom=None):
    """Per protocol: force vs time, force vs delta and ZP volume: data, FOM prediction,
    surrogate and (where its protocol is covered) the POD ROM at the same parameters."""
    matplotlib.use("Agg")

    n = len(targets)
    fig, axes = plt.subplots(n, 3, figsize=(14, 3.4 * n), squeeze=False)
    for (a, c, b), t in zip(axes, targets):
        e = pv[t.tag]
        dlt = t.delta()
        curves = [("FOM (R2 {:.3f})".format(e["fom"].get("r2_force", float("nan"))), e["pred"], "C3-")]
        if "surrogate_pred" in e:
            curves.append(("surrogate", e["surrogate_pred"], "C0--"))
        if "truth_pred" in e:
            curves.append(("FOM at the truth (R2 {:.3f})".format(e["truth"].get("r2_force", float("nan"))),
                           e["truth_pred"], "k:"))
        if rom is not None and t.tag in rom:
            curves.append(("POD ROM", rom[t.tag], "C2:"))
        a.plot(t.time, t.force, color="0.6", lw=0.8, label="data")
        b.plot(t.image_time, t.volume_zp, "ko", label="data")
        if dlt is not None:
            c.plot(dlt, t.force, color="0.6", lw=0.8, label="data")
        for name, pr, style in curves:
            a.plot(t.time, pr["force"], style, lw=1.2, label=name)
            if dlt is not None:
                c.plot(dlt, pr["force"], style, lw=1.2, label=name)
            if "volume_zp" in pr:
                b.plot(t.image_time, pr["volume_zp"], style, marker=".", label=name.split(" (")[0])
        a.set(xlabel="time (s)", ylabel="force (uN)", title=f"{t.tag}: force")
        c.set(xlabel="delta = u/D", ylabel="force (uN)", title=f"{t.tag}: force vs delta")
        b.set(xlabel="time (s)", ylabel="ZP V/V0", title=f"{t.tag}: ZP volume")
        for ax in (a, b, c):
            ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)


def rom_predictions(values, held, targets):
    """POD-ROM curves at the given parameters for the targets whose protocol the committed
    ROM covers (tag -> {"force", "volume_zp"} on the target's time / image grids), through
    the common ``simulate(..., model="rom")``; parameters outside its box are skipped."""
    if not _data(ROM_FILE).exists():
        return {}
    m = rom_file.load(_data(ROM_FILE))
    out = {}
    for t in targets:
        if t.tag != m.tag:
            continue
        params = dict(held) | dict(values) | {"D": t.D, "t_zp": t.t_zp}
        try:
            ds = simulate(t.case, t.protocol, params, model="rom", rom=m)
        except InputError as exc:
            log.info("ROM curves skipped for %s: %s", t.tag, exc)
            continue
        tt = ds.time.values
        out[t.tag] = {"force": np.interp(t.time, tt, ds.force.values),
                      "volume_zp": np.interp(t.image_time, tt, ds.volume_zp.values)}
    return out


def run(preset: str = "quick", out="out/pipeline", stage: str | None = None, workers: int = 2):
    if preset not in PRESETS:
        raise InputError("--preset", f"must be one of {', '.join(PRESETS)}, got {preset!r}")
    if stage is not None and stage not in STAGES:
        raise InputError("--stage", f"must be one of {', '.join(STAGES)}, got {stage!r}")
    r = Runner(PRESETS[preset], out, workers)
    with Progress(f"pipeline {preset}", len(STAGES), "stages", terminal=False) as bar:
        r.bar = bar
        return _run_stages(r, preset, stage)


def _run_stages(r, preset, stage):

    def f(name):
        return stage == name
    t0 = time.perf_counter()
    ds = r.dataset(f("dataset"))
    r.state["rom"] = r.rom() if r.p.rom else {
        "status": f"not in the {preset} preset: the committed ROM emulates the default FOM"}
    s = r.surrogate(ds, f("surrogate"))
    sc = r.screen(s, f("screen"))
    y = r.synth(s, f("synth"))
    c = r.calibrate(s, y, f("calibrate"), sc)
    r.validate(s, y, c, f("validate"))
    r.fields(c, s, f("fields"))
    if r.p.discrepancy:
        r.discrepancy(y, f("discrepancy"))
    else:
        r.state["discrepancy"] = {"status": f"not run in the {preset} preset (see tests/test_discrepancy.py)"}
    r.state["speed"] = r.speed(s)
    r._save()
    path = html.write_report(r.out, r.state, preset)
    r.state["report"] = {"file": str(path)}
    r.state["total_seconds"] = time.perf_counter() - t0
    r._save()
    return path, r.state
