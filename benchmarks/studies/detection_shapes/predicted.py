"""Predicted detection limits against the measured ones (issue 50, item 4).

Question: does the linearised power of the likelihood-ratio test (discrepancy.workflow.detection)
tell, from one control's data, the strengths benchmarks/discrepancy_detection.py measures over
20 noise seeds, at each shape?

Run:
    python benchmarks/studies/detection_shapes/predicted.py \
        [--measured benchmarks/discrepancy_detection_shapes.json] [--out benchmarks/studies/detection_shapes/predicted.json]
        [--again]   (compare the predictions already in OUT with the measured limits anew)

Method: the drawn benchmark's control-0 data (truth, 0.05 uN noise, its three short
protocols, coarse mesh, the FOM's fast integration), the workflow's baseline calibration and
linearisation at it, and workflow.detection on the linear fits (no refinement: a control has
nothing to refine). Each candidate's signature at strength 1 is taken at the nodes of its shape
range (ooplasm 1, 7.1, 50 s; damage 60, 424, 3000 Pa; friction slip 2e-8, 1e-6 m), of which
1 s / 50 s and 60 / 3000 Pa are the measured shapes 0.2x and 10x the reference.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import tempfile
from pathlib import Path

from oomech import provenance

BENCH = Path(__file__).resolve().parents[2]


def _load(name):
    spec = importlib.util.spec_from_file_location(name, BENCH / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main(argv=None):
    from oomech.discrepancy import workflow

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--measured", default="benchmarks/discrepancy_detection_shapes.json")
    ap.add_argument("--out", default="benchmarks/studies/detection_shapes/predicted.json")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--again", action="store_true",
                    help="take the predictions of an earlier run from OUT and compare them anew (no FOM run)")
    a = ap.parse_args(argv)
    drawn = _load("discrepancy_drawn")
    if a.again:
        old = json.loads(Path(a.out).read_text())
        theta, runs = old["baseline"], old["fom_runs"]
        predicted = [{k: r[k] for k in ("name", "shape_parameter", "shape", "strength", "interpolated") if k in r}
                     for r in old["rows"]]
    else:
        (case,) = [c for c in drawn.draw() if c["id"] == "control-0"]
        settings = workflow.Settings(free=("c0", "k_ref"), workers=a.workers, solver=drawn.SOLVER, propose=False)
        with tempfile.TemporaryDirectory(prefix="oomech-predicted-") as tmp:
            tg = drawn.data(case, Path(tmp))
            with workflow.FOM(settings.mesh, None, a.workers, settings.imaging, workflow.solver_table(settings)) as fom:
                theta = workflow.calibrate_baseline(tg, settings, fom)
                lin = workflow.linearise(tg, theta, settings, fom)
                fitted = workflow.fit_candidates(tg, lin, settings)
                runs = fom.runs
        predicted = workflow.detection(lin, fitted, settings)
        # and at the shapes the limits are measured at, the drawn range's ends and the
        # reference (the signature interpolated between nodes)
        at = {n: [ref * lo, ref, ref * hi] for n, (_, ref, lo, hi) in drawn.SHAPES.items()}
        predicted += [r | {"interpolated": True} for r in workflow.detection(lin, fitted, settings, shapes=at)
                      if r["name"] in at]
    measured = json.loads(Path(a.measured).read_text()) if Path(a.measured).is_file() else {}
    shapes = drawn.SHAPES
    rows = []
    for p in predicted:
        sf = None
        if p["shape"] is not None and p["name"] in shapes:
            sf = p["shape"] / shapes[p["name"]][1]
        meas = None
        by = (measured.get("limits_by_shape") or {}).get(p["name"], {})
        for k, v in by.items():
            if sf is not None and abs(float(k) / sf - 1.0) < 0.02:
                meas = {"shape_factor": float(k), "limit": v}
        if sf is None and p["name"] in (measured.get("limits") or {}):
            meas = {"shape_factor": 1.0, "limit": measured["limits"][p["name"]]}
        rows.append(p | {"shape_factor": sf, "measured": meas})
        print(p["name"], p["shape"], "(interpolated)" if p.get("interpolated") else "(node)", "predicted",
              p["strength"], "measured", meas, flush=True)
    provenance.write({"question": __doc__.splitlines()[0], "baseline": theta, "fom_runs": runs, "rows": rows},
                     Path(a.out), argv)


if __name__ == "__main__":
    main()
