"""Detection limits of the discrepancy workflow (issue 50, item 4).

Question: how strong must each library effect be before the workflow names it in >= 90 %
of noise seeds, at the blind benchmark's noise level (0.05 uN) and protocols?

Run (resumable: finished (candidate, strength, shape) points are kept in OUT with the suffix .jsonl):
    python benchmarks/discrepancy_detection.py [--strengths 0.3,0.5,1.0,-0.3,-0.5,-1.0] [--seeds 20]
        [--shapes 1] [--only NAME] [--out benchmarks/discrepancy_detection.json]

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

Shapes. ``--shapes`` takes multiples of a family's reference shape (relaxation time,
damage energy scale, friction slip length: discrepancy_drawn.SHAPES), the range the drawn
benchmark samples them from; a candidate without a shape is measured at its one form.
Each shape has its own curve and limit (``limits_by_shape``: name -> {shape factor:
limit}), and the drawn benchmark reads a case's limit at the measured shape nearest its
own (in log scale).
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


def point(candidate, factor: float, seeds: int, workers: int = 2, shape_factor: float = 1.0) -> dict:
    """Detection rate of ``candidate`` at ``factor`` x its reference strength and
    ``shape_factor`` x its reference shape (discrepancy_drawn.SHAPES)."""
    from oomech.discrepancy import workflow

    drawn = _drawn()
    shape = None
    if shape_factor != 1.0:
        if candidate.name not in drawn.SHAPES:
            raise ValueError(f"{candidate.name} has no shape parameter")
        shape = drawn.SHAPES[candidate.name][1] * shape_factor
    case = {"id": f"{candidate.name}-{factor:g}-shape{shape_factor:g}", "kind": "effect", "name": candidate.name,
            "hidden": {k: v for k, v in candidate.apply(drawn.TRUTH, factor, shape).items()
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
        with workflow.FOM(settings.mesh, None, workers, settings.imaging, workflow.solver_table(settings)) as fom:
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
    return {"candidate": candidate.name, "factor": factor, "strength": factor, "shape_factor": shape_factor,
            "hidden": case["hidden"], "seeds": seeds,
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


def figure_curves(result: dict) -> dict:
    """The figure's lines: each curve at the reference shape, and each further shape's."""
    out = dict(result["curves"])
    for name, shapes in result.get("shape_curves", {}).items():
        for sf, pts in shapes.items():
            if float(sf) != 1.0:
                out[f"{name}, shape x{sf}"] = pts
    return out


def tabulate(points) -> dict:
    """curves (name -> points at the reference shape), limits (name -> limit there),
    shape_curves (name -> shape factor -> points) and limits_by_shape (name -> shape factor
    -> limit, for the families measured at more than their reference shape)."""
    from oomech.discrepancy import candidates

    by = {}
    for p in points:
        for key, sign in ((p["candidate"], 1.0), (reversed_name(p["candidate"]), -1.0)):
            if p["factor"] * sign > 0:
                by.setdefault(key, {}).setdefault(float(p.get("shape_factor", 1.0)), []).append(p)
    order = [n for c in candidates.LIBRARY for n in (c.name, reversed_name(c.name)) if n in by]
    shape_curves = {n: {sf: sorted(by[n][sf], key=lambda p: abs(p["factor"])) for sf in sorted(by[n])} for n in order}
    return {"limits": {n: limit(s[1.0]) for n, s in shape_curves.items() if 1.0 in s},
            "curves": {n: s[1.0] for n, s in shape_curves.items() if 1.0 in s},
            "limits_by_shape": {n: {f"{sf:g}": limit(pts) for sf, pts in s.items()}
                                for n, s in shape_curves.items() if len(s) > 1},
            "shape_curves": {n: {f"{sf:g}": pts for sf, pts in s.items()} for n, s in shape_curves.items() if len(s) > 1}}


def main(argv=None):
    from oomech.discrepancy import candidates
    from oomech.reports import discrepancy as report

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--strengths", default="0.3,0.5,1.0,-0.3,-0.5,-1.0",
                    help="multiples of the reference strength (negative: reversed, for log-scaled effects only)")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--shapes", default="1",
                    help="multiples of each family's reference shape (candidates without one: 1 only)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only", action="append", default=[], help="only candidates whose name contains this")
    ap.add_argument("--out", default="benchmarks/discrepancy_detection.json")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    out = Path(a.out)
    jl = out.with_suffix(".jsonl")
    # rows written before the shapes were measured are at the reference shape
    done = _drawn().read_jsonl(jl, lambda p: (p["candidate"], p["factor"], p.get("shape_factor", 1.0)))
    factors = [float(x) for x in a.strengths.split(",")]
    shapes = [float(x) for x in a.shapes.split(",")]
    families = _drawn().SHAPES
    lib = [c for c in candidates.LIBRARY if not a.only or any(o in c.name for o in a.only)]
    for c in lib:
        for sf in shapes if c.name in families else [1.0]:
            for f in factors:
                if (c.name, f, sf) in done or (f < 0 and not c.log):     # only a log-scaled effect reverses
                    continue
                p = point(c, f, a.seeds, a.workers, sf)
                done[(c.name, f, sf)] = p
                with jl.open("a") as fh:
                    fh.write(json.dumps(p, default=float) + "\n")
                print(f"{c.name} x{f:g} shape x{sf:g}: rate {p['rate']:.2f} {p['answers']} ({p['seconds']:.0f} s)",
                      flush=True)
    result = {"question": "smallest strength named in >= 90 % of noise seeds, per candidate and shape",
              "noise_uN": _drawn().NOISE_UN, "seeds": a.seeds} | tabulate(done.values())
    provenance.write(result, out, argv)
    report.detection_figure(figure_curves(result), out.with_suffix(".png"))
    print(json.dumps(result["limits"], indent=1))


if __name__ == "__main__":
    main()
