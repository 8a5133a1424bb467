"""The drawn blind benchmark of the discrepancy workflow (issue 50).

Question: does the workflow name a missing effect correctly when the effect comes in a form
its candidate does not assume, stay silent on controls, and refuse decoys it has no
candidate for?

Run (resumable: finished cases are kept in OUT with the suffix .jsonl and skipped on a rerun):
    python benchmarks/discrepancy_drawn.py [--seed 2026] [--out benchmarks/discrepancy_drawn.json]
        [--limits benchmarks/discrepancy_detection.json ...] [--only KIND] [--max-cases N]
        [--rows EARLIER.jsonl]   (score an earlier run's cases against other limits; runs none)

The cases are drawn, not listed (numpy Generator, ``--seed``): each library effect with its
strength log-uniform in 0.3-2x the candidate's reference and its shape (relaxation time,
damage energy scale, friction slip length) log-uniform in 0.2-10x the reference's (the
slip length 0.4-10x); the anisotropy reversed on a coin flip. Controls without an effect
and decoys outside the library: a changed permeability law (Holmes-Mow alpha2), a changed
fibre inclination profile (Eq. 6's a, b), changed matrix and fibre exponents (c2, c3) and a
specimen geometry off from the one stated to the model (D or the ZP thickness). Each case
synthesises one virtual oocyte per protocol (compression relaxation, compression cycle,
indentation relaxation; short protocols, coarse mesh, 0.05 uN force noise, a noise seed
per case) with the FOM's fast integration for data and workflow alike (the cases test the
naming on the FOM's own discrete answer), and the workflow sees only the data.

Scored: a library effect counts 1 where named, 1/2 where the answer is "ambiguous: X or Y"
with the right X; a control or decoy is *claimed* where a candidate is named (or two, in
an ambiguous answer), except that a geometry decoy answered with the error of the geometry
it changed (the nuisance candidates "ZP thickness error", "diameter error") is answered
right; an ambiguous answer with one right and one wrong name is half a claim. Where an
effect is named, the held-out force gap before and after.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import tempfile
import time
from pathlib import Path

import numpy as np

from oomech import provenance
from oomech.fom.solver_table import FAST

TRUTH = {"c0": 2.0e4, "k_ref": 8e-13}
NOISE_UN = 0.05
SOLVER = tuple(sorted(FAST.items()))       # the FOM's fast integration (fom.solver_table.FAST)
#: reference shape of each family (the candidate's fixed value) and the drawn factor range
SHAPES = {"ooplasm viscoelasticity": ("op_visc_time", 5.0, 0.2, 10.0),
          "zona damage": ("damage_energy", 300.0, 0.2, 10.0),
          "contact friction": ("slip_reg", 5e-8, 0.4, 10.0)}
DEFAULTS = {"alpha2": 5.4603, "theta_a": -14.36, "theta_b": 22.87, "c2": 0.26454, "c3": 1.0523}
PLAN = (("compression", "relax"), ("compression", "cycle"), ("indentation", "relax"))
PROTOCOLS = {"relax": "0 0\n3 0.4\n9 0.4\n", "cycle": "0 0\n4 0.4\n8 0\n"}


def _logu(rng, lo, hi) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def draw(seed: int = 2026, per_effect: int = 6, controls: int = 8, per_decoy: int = 2) -> list:
    """The cases: dicts with id, kind (control / effect / decoy), name, the hidden FOM
    parameters, the drawn factors and a noise seed."""
    from oomech.discrepancy import candidates

    rng = np.random.default_rng(seed)
    out = [{"id": f"control-{i}", "kind": "control", "name": "none", "hidden": {}} for i in range(controls)]
    for c in candidates.LIBRARY:
        for i in range(per_effect):
            f = _logu(rng, 0.3, 2.0)
            row = {"id": f"{c.name}-{i}", "kind": "effect", "name": c.name, "strength_factor": f}
            s = f * (-1.0 if c.log and rng.random() < 0.5 else 1.0)
            shape = None
            if c.name in SHAPES:
                _, ref, lo, hi = SHAPES[c.name]
                row["shape_factor"] = _logu(rng, lo, hi)
                shape = ref * row["shape_factor"]
            row["strength"] = s
            full = c.apply(TRUTH, s, shape)
            row["hidden"] = {k: v for k, v in full.items() if k not in TRUTH or v != TRUTH[k]}
            out.append(row)
    for i in range(per_decoy):
        up = rng.random() < 0.5
        f = _logu(rng, 2.0, 3.0) if up else 1.0 / _logu(rng, 2.0, 3.0)
        out.append({"id": f"decoy-permeability-{i}", "kind": "decoy", "name": "permeability law",
                    "hidden": {"alpha2": DEFAULTS["alpha2"] * f}})
        out.append({"id": f"decoy-inclination-{i}", "kind": "decoy", "name": "fibre inclination profile",
                    "hidden": {"theta_a": DEFAULTS["theta_a"] + float(rng.choice([-1, 1]) * rng.uniform(2.0, 5.0)),
                               "theta_b": DEFAULTS["theta_b"] * _logu(rng, 0.7, 1.4)}})
        out.append({"id": f"decoy-matrix-exponent-{i}", "kind": "decoy", "name": "matrix exponent",
                    "hidden": {"c2": float(rng.uniform(0.5, 1.0))}})
        out.append({"id": f"decoy-fibre-exponent-{i}", "kind": "decoy", "name": "fibre exponent",
                    "hidden": {"c3": float(rng.uniform(1.25, 1.6))}})
        which = "D" if i % 2 == 0 else "t_zp"
        off = float(rng.choice([-1, 1]) * (rng.uniform(0.03, 0.06) if which == "D" else rng.uniform(0.1, 0.2)))
        out.append({"id": f"decoy-geometry-{i}", "kind": "decoy", "name": "geometry off", "hidden": {},
                    "geometry": {which: off}})
    for k, row in enumerate(out):
        row["noise_seed"] = 1000 + 10 * k
    return out


def data(case: dict, folder: Path, noise_uN: float = NOISE_UN, mesh: str = "coarse") -> list:
    """The case's virtual experiment: one target per protocol of the plan."""
    from oomech.calibration import targets as T
    from oomech.datasets import synth
    from oomech.fom.parameters import Parameters

    for name, text in PROTOCOLS.items():
        (folder / f"{name}.txt").write_text(text)
    truth = Parameters(TRUTH)
    hidden = case["hidden"]
    geo = case.get("geometry", {})
    out = []
    for i, (load, prot) in enumerate(PLAN):
        base = synth.SynthSpec()
        spec = synth.SynthSpec(n_specimens=1, case=load, protocol=str(folder / f"{prot}.txt"), mesh=mesh,
                               seed=case["noise_seed"] + i, scatter=(), D_sd=0.0, t_zp_sd=0.0,
                               force_noise_uN=noise_uN, solver=SOLVER,
                               D_mean=base.D_mean * (1 + geo.get("D", 0.0)),
                               t_zp_mean=base.t_zp_mean * (1 + geo.get("t_zp", 0.0)))
        meas, _ = synth.generate(spec, truth=truth, extra_effect=(lambda p: p.replace(**hidden)) if hidden else None)
        t = T.from_measurement(meas)
        if geo:                      # the model is told the nominal geometry
            t = dataclasses.replace(t, D=base.D_mean, t_zp=base.t_zp_mean)
        out.append(t)
    return out


def score(case: dict, answer: str) -> dict:
    """credit (effects: 1 named, 1/2 ambiguous containing it) and claimed (controls, decoys)."""
    named = answer.removeprefix("ambiguous: ").split(" or ") if answer not in ("none needed", "unexplained") else []
    if case["kind"] == "effect":
        credit = 1.0 if answer == case["name"] else (0.5 if answer.startswith("ambiguous") and case["name"] in named
                                                     else 0.0)
        return {"credit": credit, "claimed": float(bool(named))}
    # a geometry decoy is answered right by the error of the geometry it changed; any other
    # name (a physical effect, or the other geometry error) is a claim, an ambiguous answer
    # with one right and one wrong name half of one
    from oomech.discrepancy import candidates

    # the nuisance candidate of each changed geometry: the one scaling "<geometry>_scale"
    right = {candidates.by_name(f"{k}_scale").name for k in case.get("geometry", {})}
    claimed = float(np.mean([n not in right for n in named])) if named else 0.0
    return {"credit": 1.0 - claimed, "claimed": claimed}


def column(answer: str) -> str:
    return "ambiguous" if answer.startswith("ambiguous") else answer


def run_case(case: dict, workers: int = 2, mesh: str = "coarse", free=("c0", "k_ref")) -> dict:
    """One case: its data and the workflow's answer, both on ``mesh`` (the benchmark's
    coarse mesh; CI's share runs on the extra-coarse one); ``free``: the baseline's
    refitted parameters (workflow.Settings.free)."""
    from oomech.discrepancy import workflow

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="oomech-drawn-") as tmp:
        tg = data(case, Path(tmp), mesh=mesh)
        res = workflow.run(tg, workflow.Settings(free=tuple(free), workers=workers, solver=SOLVER, mesh=mesh))
    held = [g for g in res.gap if g["held_out"] and g["quantity"] == "force"]
    b, a = sum(g["before"] for g in held), sum(g["after"] for g in held)
    return case | score(case, res.answer) | {
        "answer": res.answer, "reason": res.reason, "baseline": res.baseline,
        "gap_held_out_force_before": b, "gap_held_out_force_after": a if res.added else b,
        "gap_shrink": (1 - a / b) if res.added and b > 0 else 0.0,
        "alternatives": [{k: v for k, v in alt.items() if k != "gap"} for alt in res.alternatives],
        "proposal": res.proposal and {"best": res.proposal["best"], "models": res.proposal["models"]},
        "evidence": res.evidence, "detection": res.detection, "fom_runs": res.fom_runs,
        "seconds": time.perf_counter() - t0}


def limit_at(row: dict, limits: dict, by_shape: dict | None = None) -> float | None:
    """The detection limit an effect case is read against: its candidate's (a reversed,
    negative, strength: the reversed direction's own), at the measured shape nearest the
    case's shape factor in log scale where the limits were measured at several shapes
    (``by_shape``: name -> {shape factor: limit}), else at the reference shape. None: not
    reached up to the largest strength measured; a candidate without a measured limit: 0."""
    key = row["name"] + (" (reversed)" if row.get("strength", 1.0) < 0 else "")
    shapes = (by_shape or {}).get(key)
    if shapes and "shape_factor" in row:
        sf = min(shapes, key=lambda k: abs(np.log(float(k)) - np.log(row["shape_factor"])))
        return shapes[sf]
    return limits.get(key, limits.get(row["name"], 0.0))


def summary(rows: list, limits: dict | None = None, by_shape: dict | None = None) -> dict:
    from oomech.discrepancy import candidates

    cols = ["none needed"] + [c.name for c in candidates.LIBRARY + candidates.NUISANCES] + ["ambiguous", "unexplained"]
    confusion = {}
    for r in rows:
        key = r["name"] if r["kind"] != "decoy" else f"decoy: {r['name']}"
        confusion.setdefault(key, dict.fromkeys(cols, 0))[column(r["answer"])] += 1
    eff = [r for r in rows if r["kind"] == "effect"]
    def lim(r):
        return None if limits is None else limit_at(r, limits, by_shape)
    # an effect counts above its limit when the limit is reached at or below its strength;
    # never (None: not reached up to the largest measured strength) means below
    above = [r for r in eff if limits is None or (lim(r) is not None and r["strength_factor"] >= lim(r))]
    quiet = [r for r in rows if r["kind"] in ("control", "decoy")]
    named = [r for r in eff if r["credit"] == 1.0]
    return {"cases": len(rows), "effects": len(eff), "controls": sum(r["kind"] == "control" for r in rows),
            "decoys": sum(r["kind"] == "decoy" for r in rows),
            "effects_named_rate": float(np.mean([r["credit"] for r in eff])) if eff else None,
            "effects_above_limit": len(above),
            "effects_above_limit_named_rate": float(np.mean([r["credit"] for r in above])) if above else None,
            "controls_and_decoys_claimed_rate": float(np.mean([r["claimed"] for r in quiet])) if quiet else None,
            "named_gap_shrink_min": min((r["gap_shrink"] for r in named), default=None),
            "named_gap_shrink_median": float(np.median([r["gap_shrink"] for r in named])) if named else None,
            "seconds_per_case_max": max((r["seconds"] for r in rows), default=None),
            "seconds_per_case_median": float(np.median([r["seconds"] for r in rows])) if rows else None,
            "limits": limits, "limits_by_shape": by_shape or None, "confusion": confusion}


def read_jsonl(path: Path, key) -> dict:
    """The rows a resumable run has written to ``path`` (one JSON object a line), by
    ``key(row)``; empty where the file does not exist yet."""
    done = {}
    if path.is_file():
        for line in path.read_text().splitlines():
            if line.strip():
                row = json.loads(line)
                done[key(row)] = row
    return done


def read_limits(paths) -> tuple:
    """(limits, limits_by_shape) of detection-limit JSON files (None, None: no file); a
    later file's entries replace an earlier one's, candidate by candidate (a candidate's
    shapes are replaced together)."""
    if not paths:
        return None, None
    limits, by_shape = {}, {}
    for path in paths:
        d = json.loads(Path(path).read_text())
        shapes = d.get("limits_by_shape") or {}
        for name in d["limits"]:
            by_shape.pop(name, None)
        limits |= d["limits"]
        by_shape |= shapes
    return limits, by_shape


def interleaved(cases: list) -> list:
    """The run order: one case of each group (controls, each effect, each decoy kind) in
    turn, so that a partial run covers every group."""
    groups = {}
    for c in cases:
        groups.setdefault((c["kind"], c["name"]), []).append(c)
    out = []
    while any(groups.values()):
        for g in groups.values():
            if g:
                out.append(g.pop(0))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/discrepancy_drawn.json")
    ap.add_argument("--limits", action="append", default=[],
                    help="detection limits (benchmarks/discrepancy_detection.py's JSON); given more than once, "
                         "a later file's limits replace an earlier one's, candidate by candidate")
    ap.add_argument("--only", action="append", default=[], help="run only cases whose id contains this")
    ap.add_argument("--max-cases", type=int, default=None, help="stop after this many new cases (resumable)")
    ap.add_argument("--rows", default=None,
                    help="score the finished cases of this .jsonl (an earlier run's) against --limits; run none")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    out = Path(a.out)
    jl = out.with_suffix(".jsonl")
    done = read_jsonl(Path(a.rows) if a.rows else jl, lambda row: row["id"])
    cases = interleaved([c for c in draw(a.seed) if not a.only or any(o in c["id"] for o in a.only)])
    new = 0
    for c in [] if a.rows else cases:
        if c["id"] in done:
            continue
        if a.max_cases is not None and new >= a.max_cases:
            break
        row = run_case(c, a.workers)
        done[c["id"]] = row
        new += 1
        with jl.open("a") as fh:
            fh.write(json.dumps(row, default=float) + "\n")
        print(f"{c['id']}: {row['answer']} (credit {row['credit']}, {row['seconds']:.0f} s, {row['fom_runs']} runs)",
              flush=True)
    limits, by_shape = read_limits(a.limits)
    rows = [done[c["id"]] for c in draw(a.seed) if c["id"] in done]
    result = {"question": "drawn blind cases: effects named, controls and decoys not claimed, gap shrink",
              "seed": a.seed, "noise_uN": NOISE_UN, "summary": summary(rows, limits, by_shape), "rows": rows}
    provenance.write(result, out, argv)
    print(json.dumps({k: v for k, v in result["summary"].items() if k != "confusion"}, indent=1))


if __name__ == "__main__":
    main()
