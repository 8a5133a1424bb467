"""Detection limits of the discrepancy workflow (issue 50, item 4).

Question: how strong must each library effect be before the workflow names it in >= 90 %
of noise seeds, at the blind benchmark's noise level (0.05 uN) and protocols?

Run (resumable: finished (candidate, strength) points are kept in OUT with the suffix .jsonl):
    python benchmarks/discrepancy_detection.py [--strengths 0.3,0.5,1.0,-0.3,-0.5,-1.0] [--seeds 20]
        [--out benchmarks/discrepancy_detection.json]

Method. For each candidate at its reference shape and each strength (a multiple of the
reference), the noise-free virtual experiment of benchmarks/discrepancy_drawn.py is made
once. With the first noise seed the workflow runs in full: baseline calibration, the FOM's
linearisation at it, chord refinement of the candidates, naming. The other seeds reuse that
linearisation and draw only the noise again (``workflow.name`` on the same FOM runs: no
new FOM run), so the rate is the naming's at the calibrated baseline; a seed's own baseline
calibration would shift theta by the noise's small share, which the naming's refit of the
free parameters absorbs to first order. The detection rate counts the answer naming the
candidate (1), or an ambiguous answer containing it (1/2); the limit is the smallest
strength from which every larger one on the grid reaches 90 %. A log-scaled effect (the
anisotropy: k_ratio = 0.1^s) is measured in both directions, s > 0 (in-plane flow easier)
and s < 0 (through the thickness easier, ``<name> (reversed)``), each with its own limit.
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

DRAWN = Path(__file__).with_name("discrepancy_drawn.py")


def _drawn():
    import importlib.util
    spec = importlib.util.spec_from_file_location("discrepancy_drawn", DRAWN)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def point(candidate, factor: float, seeds: int, workers: int = 2) -> dict:
    """Detection rate of ``candidate`` at ``factor`` x its reference strength."""
    from oomech.discrepancy import workflow

    drawn = _drawn()
    case = {"id": f"{candidate.name}-{factor:g}", "kind": "effect", "name": candidate.name,
            "hidden": {k: v for k, v in candidate.apply(drawn.TRUTH, factor).items()
                       if k not in drawn.TRUTH or v != drawn.TRUTH[k]}, "noise_seed": 7}
    t0 = time.perf_counter()
    settings = workflow.Settings(free=("c0", "k_ref"), workers=workers, solver=drawn.SOLVER, propose=False)
    answers = []
    # the targets name their protocol files in tmp: the workflow runs while it exists
    with tempfile.TemporaryDirectory(prefix="oomech-detect-") as tmp:
        clean = drawn.data(case, Path(tmp), noise_uN=0.0)

        def noisy(seed):
            rng = np.random.default_rng(seed)
            return [dataclasses.replace(t, force=t.force + rng.normal(0.0, drawn.NOISE_UN, t.force.size))
                    for t in clean]
        with workflow.FOM(settings.mesh, None, workers, settings.imaging, settings.solver) as fom:
            first = noisy(0)
            theta = workflow.calibrate_baseline(first, settings, fom)
            lin = workflow.linearise(first, theta, settings, fom)
            lin, fitted = workflow.refine(first, lin, settings, fom)
            answers.append(workflow.name(first, lin, settings, fitted)[0].answer)
            runs = fom.runs
        for seed in range(1, seeds):
            answers.append(workflow.name(noisy(seed), lin, settings)[0].answer)
    credit = [drawn.score(case, a)["credit"] for a in answers]
    counts = {}
    for a in answers:
        counts[a] = counts.get(a, 0) + 1
    return {"candidate": candidate.name, "factor": factor, "strength": factor, "seeds": seeds,
            "rate": float(np.mean(credit)), "answers": counts, "baseline": theta, "fom_runs": runs,
            "seconds": time.perf_counter() - t0}


def reversed_name(name: str) -> str:
    """The detection-limit key of a log-scaled effect at negative strengths (reversed)."""
    return f"{name} (reversed)"


def limit(points: list, rate: float = 0.9) -> float | None:
    """The smallest factor (by magnitude) from which every larger one reaches ``rate``
    (None if the largest does not); ``points`` of one sign."""
    pts = sorted(points, key=lambda p: abs(p["factor"]))
    lim = None
    for p in reversed(pts):
        if p["rate"] >= rate:
            lim = abs(p["factor"])
        else:
            break
    return lim


def main(argv=None):
    from oomech.discrepancy import candidates
    from oomech.reports import discrepancy as report

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--strengths", default="0.3,0.5,1.0,-0.3,-0.5,-1.0",
                    help="multiples of the reference strength (negative: reversed, for log-scaled effects only)")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only", action="append", default=[], help="only candidates whose name contains this")
    ap.add_argument("--out", default="benchmarks/discrepancy_detection.json")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    out = Path(a.out)
    jl = out.with_suffix(".jsonl")
    done = _drawn().read_jsonl(jl, lambda p: (p["candidate"], p["factor"]))
    factors = [float(x) for x in a.strengths.split(",")]
    lib = [c for c in candidates.LIBRARY if not a.only or any(o in c.name for o in a.only)]
    for c in lib:
        for f in factors:
            if (c.name, f) in done or (f < 0 and not c.log):     # only a log-scaled effect reverses
                continue
            p = point(c, f, a.seeds, a.workers)
            done[(c.name, f)] = p
            with jl.open("a") as fh:
                fh.write(json.dumps(p, default=float) + "\n")
            print(f"{c.name} x{f:g}: rate {p['rate']:.2f} {p['answers']} ({p['seconds']:.0f} s)", flush=True)
    curves = {}
    for c in candidates.LIBRARY:
        for key, sign in ((c.name, 1.0), (reversed_name(c.name), -1.0)):
            pts = sorted([p for (n, f), p in done.items() if n == c.name and f * sign > 0], key=lambda p: abs(p["factor"]))
            if pts:
                curves[key] = pts
    result = {"question": "smallest strength named in >= 90 % of noise seeds, per candidate",
              "noise_uN": _drawn().NOISE_UN, "seeds": a.seeds,
              "limits": {n: limit(pts) for n, pts in curves.items()}, "curves": curves}
    provenance.write(result, out, argv)
    report.detection_figure(curves, out.with_suffix(".png"))
    print(json.dumps(result["limits"], indent=1))


if __name__ == "__main__":
    main()
