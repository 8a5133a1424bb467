"""FOM cost of this tree against an earlier commit, measured in one run.

Question: how much CPU time does a change of the FOM save (or cost) on given solver
settings and curves, and where does the time go before and after?

Settings are named as in ``fom_convergence.SETTINGS``; "defaults" is each tree's own
(since FOM revision 3 the converged defaults of issue 45; before it the fast ones), the
others mean the same solver in both trees. The earlier commit is checked out into a temporary worktree and installed there (not
editable, no dependencies: the environment's packages serve both). Each (tree, setting,
curve) runs in its own Python process, from a neutral directory, the trees alternating
over ``--repeats`` rounds; the least CPU time (``time.process_time`` in the child) of each
is kept, as this machine's times vary by about 15 % from run to run. The child also
reports steps, Newton iterations per step and the wall time spent in the constitutive
update, the rest of the assembly and the linear solves.

    python benchmarks/fom_speedup.py --baseline e36f543 --out benchmarks/fom_speedup.json
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from oomech import provenance

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

CHILD = """
import json, sys, time
sys.path.insert(0, {bench!r})
import fom_convergence as fc
from oomech import tolerances
mesh, tab = {mesh!r}, {tab!r}
point, case, protocol = {point!r}, {case!r}, {protocol!r}
fc._run("compression", "relaxation", {{}}, mesh="coarse")        # compile and warm up first
ds, cpu = fc._run(case, protocol, fc.POINTS[point], mesh=mesh, solver=tab)
a = ds.attrs
print("RESULT", json.dumps({{"cpu_s": cpu, "steps": int(a["n_steps"]), "newton_iterations_per_step":
      float(a["newton_iterations_per_step"]), "newton_rtol": tolerances.get().newton_rtol,
      "constitutive_s": float(a["time_constitutive_s"]), "assembly_s": float(a["time_assembly_s"]),
      "solve_s": float(a["time_solve_s"]), "wall_s": float(a["wall_time_s"])}}))
"""


def _child(pythonpath, mesh, tab, point, case, protocol):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    env.pop("PYTHONPATH", None)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    code = CHILD.format(bench=str(HERE), mesh=mesh, tab=tab, point=point, case=case, protocol=protocol)
    with tempfile.TemporaryDirectory() as cwd:          # not the checkout: its oomech/ would shadow
        out = subprocess.run([sys.executable, "-c", code], env=env, cwd=cwd, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(out.stderr[-2000:])
    line = [s for s in out.stdout.splitlines() if s.startswith("RESULT ")][-1]
    return json.loads(line[7:])


def _install(rev, tmp):
    tree, target = Path(tmp) / "tree", Path(tmp) / "pkg"
    subprocess.run(["git", "worktree", "add", "--detach", "-f", str(tree), rev], cwd=ROOT, check=True,
                   capture_output=True)
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--target", str(target), str(tree)], check=True, capture_output=True)
    sha = subprocess.run(["git", "rev-parse", "--short", rev], cwd=ROOT, capture_output=True, text=True,
                         check=True).stdout.strip()
    return tree, target, sha


def main(argv=None):
    sys.path.insert(0, str(HERE))
    import fom_convergence as fc

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True, help="the earlier commit (any git revision)")
    ap.add_argument("--settings", default="implicit2-ramp0.005-tol0.5-graded,accurate-coarse",
                    help=f"comma-separated of {', '.join(fc.SETTINGS)}")
    ap.add_argument("--curves", default="table1:compression:relaxation,table1:indentation:cyclic",
                    help="comma-separated point:case:protocol")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default=str(HERE / "fom_speedup.json"))
    a = ap.parse_args(argv)
    curves = [tuple(c.split(":")) for c in a.curves.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        tree, target, base_sha = _install(a.baseline, tmp)
        try:
            rows = {}
            for _ in range(a.repeats):
                for name in a.settings.split(","):
                    mesh, tab = fc.SETTINGS[name]
                    for point, case, protocol in curves:
                        key = f"{name} {point}/{case}_{protocol}"
                        for label, path in (("baseline", str(target)), ("this tree", None)):
                            r = _child(path, mesh, _as_before(tab, fc) if path else tab, point, case, protocol)
                            old = rows.setdefault(key, {}).get(label)
                            if old is None or r["cpu_s"] < old["cpu_s"]:
                                rows[key][label] = r
                            print(key, label, json.dumps(r), flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, capture_output=True)
    for r in rows.values():
        r["cpu_ratio"] = r["this tree"]["cpu_s"] / r["baseline"]["cpu_s"]
    total = {lab: sum(r[lab]["cpu_s"] for r in rows.values()) for lab in ("baseline", "this tree")}
    # each setting of this tree against each setting of the baseline, summed over the curves
    names = a.settings.split(",")
    cross = {f"{n} (this tree) / {b} (baseline)": sum(rows[f"{n} {c}"]["this tree"]["cpu_s"] for c in _keys(curves))
             / sum(rows[f"{b} {c}"]["baseline"]["cpu_s"] for c in _keys(curves)) for n in names for b in names}
    provenance.write({"question": __doc__.splitlines()[0], "baseline": base_sha,
                   "repeats": a.repeats, "runs": rows, "cpu_s": total,
                   "cpu_ratio": total["this tree"] / total["baseline"], "cpu_ratios": cross}, a.out)


def _as_before(tab, fc):
    """A setting's table as a tree before FOM revision 3 takes it: the entries that only
    restate that tree's defaults (``fom_convergence._OLD``) dropped, as it knows neither
    ``viscous_stretch`` nor 0 for a switched-off control. "defaults" (None) stays the
    baseline's own defaults."""
    if tab is None:
        return None
    return {k: v for k, v in tab.items() if k not in fc._OLD or fc._OLD[k] != v}


def _keys(curves):
    return [f"{p}/{c}_{q}" for p, c, q in curves]


if __name__ == "__main__":
    main()
