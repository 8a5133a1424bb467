"""Blind tests of the discrepancy workflow: a confusion matrix (hidden vs named).

Run: python benchmarks/discrepancy_blind.py [--variants 3] [--out benchmarks/discrepancy_blind.json]
Each case synthesises one virtual oocyte per protocol (compression relaxation, compression
cycle, indentation relaxation; short protocols, coarse mesh, 0.05 uN noise) with one
hidden effect of the library at 0.7x, 1x and 1.4x its reference strength (different noise
seeds), plus three controls without any effect and decoys outside the library (fibre
exponent c3 raised, ZP matrix volumetric exponent c2 raised); the workflow sees only the
data. A decoy is answered correctly by "unexplained" (no candidate claimed).
"""
from __future__ import annotations

import argparse
import json
import logging
import tempfile
import time
from pathlib import Path

import numpy as np

from oomech import provenance

DECOY_C2 = 0.8      # volumetric exponent of the ZP matrix (0.26 in the paper's fit)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--variants", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/discrepancy_blind.json")
    ap.add_argument("--rescore", metavar="FILE", help="only recompute the summary of a written result file")
    ap.add_argument("--only", action="append", default=[], help="run only the cases whose hidden name contains this")
    ap.add_argument("--decoy", action="append", default=[], metavar="NAME=VALUE",
                    help="replace the decoys by this one (repeatable), e.g. c2=0.8")
    a = ap.parse_args(argv)
    if a.rescore:
        return rescore(a.rescore)
    logging.basicConfig(level=logging.WARNING)

    from oomech.calibration import targets as T
    from oomech.datasets import synth
    from oomech.discrepancy import candidates, workflow
    from oomech.fom.parameters import Parameters

    d = Path(tempfile.mkdtemp())
    (d / "relax.txt").write_text("0 0\n3 0.4\n9 0.4\n")
    (d / "cycle.txt").write_text("0 0\n4 0.4\n8 0\n")
    plan = [("compression", str(d / "relax.txt")), ("compression", str(d / "cycle.txt")),
            ("indentation", str(d / "relax.txt"))]
    truth_values = {"c0": 2.0e4, "k_ref": 8e-13}
    truth = Parameters(truth_values)
    factors = [0.7, 1.0, 1.4][: a.variants]
    cases = [("none", {}, 100 + 10 * i) for i in range(a.variants)]
    for c in candidates.LIBRARY:
        for i, f in enumerate(factors):
            cases.append((c.name, c.values(f), 200 + 10 * i))      # the FOM's own switch, at the truth
    decoys = [("decoy: fibre exponent", {"c3": 1.3}), ("decoy: matrix compressibility", {"c2": DECOY_C2})]
    if a.decoy:
        decoys = [(f"decoy: {d.split('=')[0]}", {d.split("=")[0]: float(d.split("=")[1])}) for d in a.decoy]
    cases += [(n, h, 300 + 10 * i) for i, (n, h) in enumerate(decoys)]
    if a.only:
        cases = [c for c in cases if any(o in c[0] for o in a.only)]
    rows = []
    for name, hidden, seed in cases:
        t0 = time.perf_counter()
        tg = []
        for i, (case, prot) in enumerate(plan):
            spec = synth.SynthSpec(n_specimens=1, case=case, protocol=prot, mesh="coarse", seed=seed + i, scatter=(),
                                   D_sd=0.0, t_zp_sd=0.0, force_noise_uN=0.05)
            meas, _ = synth.generate(spec, truth=truth, extra_effect=(lambda p, h=hidden: p.replace(**h)) if hidden else None)
            tg.append(T.from_measurement(meas))
        res = workflow.run(tg, workflow.Settings(free=("c0", "k_ref"), workers=a.workers))
        held = [g for g in res.gap if g["held_out"] and g["quantity"] == "force"]
        b, af = sum(g["before"] for g in held), sum(g["after"] for g in held)
        rows.append({"hidden": name, "hidden_parameters": hidden, "named": res.answer,
                     "expected": expected_answer(name), "correct": is_correct(name, res.answer), "gap_shrink_force_held_out": (1 - af / b) if res.added and b else 0.0,
                     "reason": res.reason, "baseline": res.baseline, "fom_runs": res.fom_runs, "seconds": time.perf_counter() - t0,
                     "scores": [{"name": sc.name, "strength": sc.strength, "lopo": sc.lopo, "ic": sc.ic}
                                for sc in [res.baseline_score] + list(res.scores)]})
        print(f"{name:32s} -> {res.answer:28s} {'ok' if rows[-1]['correct'] else 'WRONG'} "
              f"shrink {100 * rows[-1]['gap_shrink_force_held_out']:.0f} %  ({rows[-1]['seconds']:.0f} s) | {res.reason}", flush=True)
    res = summarise(rows)
    provenance.write(json.loads(json.dumps(res)), a.out)
    print(json.dumps({"accuracy": res["accuracy"], "confusion": res["confusion"]}, indent=1))


def expected_answer(hidden: str) -> str:
    return "none needed" if hidden == "none" else ("no candidate" if hidden.startswith("decoy") else hidden)


def is_correct(hidden: str, named: str) -> bool:
    """A library effect must be named; a control needs none; a decoy, outside the library,
    must not be claimed by a candidate ("unexplained", or "none needed" where it leaves no
    gap above the noise)."""
    from oomech.discrepancy import candidates
    if hidden.startswith("decoy"):
        return named not in {c.name for c in candidates.LIBRARY}
    return named == expected_answer(hidden)


def summarise(rows) -> dict:
    from oomech.discrepancy import candidates
    for r in rows:
        r["expected"], r["correct"] = expected_answer(r["hidden"]), is_correct(r["hidden"], r["named"])
    labels = ["none needed"] + [c.name for c in candidates.LIBRARY] + ["unexplained"]
    hidden_labels = ["none"] + [c.name for c in candidates.LIBRARY] + sorted({r["hidden"] for r in rows if r["hidden"].startswith("decoy")})
    matrix = {h: {n: sum(1 for r in rows if r["hidden"] == h and r["named"] == n) for n in labels} for h in hidden_labels}
    named = [r for r in rows if r["correct"] and r["expected"] not in ("none needed", "no candidate")]
    return {"cases": rows, "confusion": matrix,
            "accuracy": sum(r["correct"] for r in rows) / len(rows),
            "accuracy_per_hidden": {h: float(np.mean([r["correct"] for r in rows if r["hidden"] == h])) for h in hidden_labels
                                    if any(r["hidden"] == h for r in rows)},
            "named_cases_gap_shrink_min": min((r["gap_shrink_force_held_out"] for r in named), default=None),
            "seconds_per_case_max": max(r["seconds"] for r in rows)}


def rescore(path):
    """Recompute correctness, confusion matrix and accuracy of a written result file."""
    rows = json.loads(Path(path).read_text())["cases"]
    provenance.write(json.loads(json.dumps(summarise(rows))), path)


if __name__ == "__main__":
    main()
