"""Study: what does stopping an overflowing fibre update at once save on the discrepancy
benchmark's runs, and does it change a curve?

The drawn discrepancy benchmark (benchmarks/discrepancy_drawn.py) runs its three short
protocols with the FOM's fast integration on the coarse mesh. Some of its compression
cycles took four times the CPU of others with the same steps and Newton iterations: at an
overshooting Newton trial (fibres stretched 4-6x) exp(q g) overflows and the point loop ran
the nested fibre scheme to its iteration limit. This script runs the benchmark's control
case's three protocols at the baseline fitted to it and at its k_ref derivative point, in
this tree and in a worktree of an earlier commit (benchmarks/fom_speedup.py's install),
each tree in its own process, and writes the CPU time of each run, the ratio, and whether
the curves are equal bit for bit.

    python benchmarks/studies/overflow_stop/overflow_stop.py --baseline 0f92246 \
        --out benchmarks/studies/overflow_stop/overflow_stop.json
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from oomech import provenance

HERE = Path(__file__).resolve().parent
BENCH = HERE.parents[1]

#: the control case's fitted baseline (c0, k_ref) and its k_ref derivative point (log step 0.05)
POINTS = {"baseline": {"c0": 19994.774030819164, "k_ref": 8.081715250707403e-13},
          "k_ref derivative": {"c0": 19994.774030819164, "k_ref": 8.081715250707403e-13 * float(np.exp(0.05))}}

CHILD = """
import json, sys, tempfile, time
from pathlib import Path
import numpy as np
sys.path.insert(0, {bench!r})
import discrepancy_drawn as dd
from oomech.calibration import models as cm
case = next(c for c in dd.draw() if c["id"] == "control-1")
out = {{}}
with tempfile.TemporaryDirectory() as tmp:
    tg = dd.data(case, Path(tmp))               # also compiles and warms up
    for label, values in {points!r}.items():
        for t in tg:
            t0 = time.process_time()
            ds, d = cm.fom_run(values, t, "coarse", True, dict(dd.SOLVER), None)
            out[label + " " + t.tag] = {{"cpu_s": time.process_time() - t0, "steps": int(ds.attrs["n_steps"]),
                "newton_iterations": int(ds.attrs["n_newton_iterations"]),
                "constitutive_s": float(ds.attrs["time_constitutive_s"]),
                "force": np.asarray(d["force"]).tolist(), "volume_zp": np.asarray(d["volume_zp"]).tolist()}}
print("RESULT", json.dumps(out))
"""


def _child(pythonpath):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    env.pop("PYTHONPATH", None)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    code = CHILD.format(bench=str(BENCH), points=POINTS)
    with tempfile.TemporaryDirectory() as cwd:
        r = subprocess.run([sys.executable, "-c", code], env=env, cwd=cwd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(r.stderr[-2000:])
    return json.loads([s for s in r.stdout.splitlines() if s.startswith("RESULT ")][-1][7:])


def main(argv=None):
    sys.path.insert(0, str(BENCH))
    import fom_speedup

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True)
    ap.add_argument("--out", default=str(HERE / "overflow_stop.json"))
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tree, target, sha = fom_speedup._install(a.baseline, tmp)
        try:
            before = _child(str(target))
            after = _child(None)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=fom_speedup.ROOT,
                           capture_output=True)
    runs = {}
    for k in after:
        b, n = before[k], after[k]
        runs[k] = {"baseline_cpu_s": b["cpu_s"], "this_tree_cpu_s": n["cpu_s"], "cpu_ratio": n["cpu_s"] / b["cpu_s"],
                   "steps": [b["steps"], n["steps"]], "newton_iterations": [b["newton_iterations"], n["newton_iterations"]],
                   "constitutive_s": [b["constitutive_s"], n["constitutive_s"]],
                   "curves_equal": bool(np.array_equal(b["force"], n["force"], equal_nan=True)
                                        and np.array_equal(b["volume_zp"], n["volume_zp"], equal_nan=True))}
        print(k, json.dumps(runs[k]), flush=True)
    tb = sum(r["baseline_cpu_s"] for r in runs.values())
    tn = sum(r["this_tree_cpu_s"] for r in runs.values())
    provenance.write({"question": __doc__.splitlines()[0], "baseline": sha, "runs": runs,
                      "cpu_s": {"baseline": tb, "this tree": tn}, "cpu_ratio": tn / tb,
                      "all_curves_equal": all(r["curves_equal"] for r in runs.values())}, a.out, argv)


if __name__ == "__main__":
    main()
