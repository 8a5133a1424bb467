"""One command for the benchmarks behind the README's goals table: runs each (or reuses
its JSON with --reuse) and writes benchmarks/results.json, one flat key per number the
README and docs/status.md quote, each from the file they cite.

Run: python benchmarks/run_all.py [--reuse] [--skip NAME,...] [--out FILE]

SOURCES lists each sub-benchmark's JSON and the command that writes it (run from the
checkout's root; the whole set takes about 6 h on 2 cores, most of it the drawn blind
discrepancy cases and the FOM's convergence scoring). ``--reuse`` runs nothing and only
collects the committed files; ``--skip`` leaves some out of a full run (their files are
collected as they are).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from oomech import provenance

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PY = sys.executable
GRIDDED = "datasets/reference/gridded"
#: the FOM defaults' setting in fom_convergence.py (FOM revision 5)
DEFAULTS_SETTING = "implicit2-path-ramp0.0025-slow2-tol0.5r0.02v2.5e-4-graded-layers"
#: name -> (JSON beside this file, the command that writes it)
SOURCES = {
    "fom_convergence": ("fom_convergence_layers_adaptive.json", [
        PY, "benchmarks/fom_convergence.py", "score", "--points", "all", "--curves", "all",
        "--setting", DEFAULTS_SETTING, "--out", "benchmarks/fom_convergence_layers_adaptive.json", "--merge"]),
    "fom_speedup": ("fom_speedup_rev5.json", [
        PY, "benchmarks/fom_speedup.py", "--baseline", "e36f543", "--settings", "defaults,accurate-coarse", "--curves",
        "table1:compression:relaxation,table1:compression:cyclic,table1:indentation:relaxation,"
        "table1:indentation:cyclic", "--repeats", "1", "--out", "benchmarks/fom_speedup_rev5.json"]),
    "campaign_throughput": ("campaign_throughput.json", [
        PY, "benchmarks/campaign_throughput.py", "--out", "benchmarks/campaign_throughput.json"]),
    "rom_galerkin": ("rom_galerkin.json", [PY, "benchmarks/rom_galerkin.py", "--out", "benchmarks/rom_galerkin.json"]),
    "surrogate_benchmark": ("surrogate_benchmark_gridded.json", [
        PY, "benchmarks/surrogate_benchmark.py", f"{GRIDDED}/run/campaign.nc", "--sizes", "full", "--hidden",
        "256,256,256,256,256", "--model-out", f"{GRIDDED}/surrogate.npz", "--out",
        "benchmarks/surrogate_benchmark_gridded.json"]),
    "surrogate_splits": ("surrogate_splits_rwarp8.json", [
        PY, "benchmarks/surrogate_splits.py", f"{GRIDDED}/surrogate_rwarp8.npz", f"{GRIDDED}/surrogate_warp8.npz",
        "--out", "benchmarks/surrogate_splits_rwarp8.json"]),
    "surrogate_timing": ("surrogate_timing_gridded_rwarp8.json", [
        PY, "benchmarks/surrogate_benchmark.py", f"{GRIDDED}/run/campaign.nc", "--model", f"{GRIDDED}/surrogate_rwarp8.npz",
        "--compare", f"{GRIDDED}/surrogate_warp8.npz", "--repeats", "8", "--out",
        "benchmarks/surrogate_timing_gridded_rwarp8.json"]),
    "history_timing": ("history_timing.json", [PY, "benchmarks/history_timing.py", "--out",
                                              "benchmarks/history_timing.json"]),
    "calibration_benchmark": ("calibration_benchmark.json", [
        PY, "benchmarks/calibration_benchmark.py", "--fom-evals", "28", "--out", "benchmarks/calibration_benchmark.json"]),
    "discrepancy_drawn": ("discrepancy_drawn.json", [
        PY, "benchmarks/discrepancy_drawn.py", "--limits", "benchmarks/discrepancy_detection.json",
        "--limits", "benchmarks/discrepancy_detection_shapes.json", "--out", "benchmarks/discrepancy_drawn.json"]),
}
SPLITS_MODEL = f"{GRIDDED}/surrogate_rwarp8.npz"


def _get(d: dict, *path):
    for k in path:
        if not isinstance(d, dict):
            return None
        d = d.get(k)
    return d


def collect(load) -> dict:
    """The flat keys from the sub-benchmarks' results (``load(name)``: its JSON, {} when absent)."""
    conv, speed, ct, rg = load("fom_convergence"), load("fom_speedup"), load("campaign_throughput"), load("rom_galerkin")
    sb, ss, st = load("surrogate_benchmark"), load("surrogate_splits"), load("surrogate_timing")
    ht, cb, dd = load("history_timing"), load("calibration_benchmark"), load("discrepancy_drawn")
    curves = _get(conv, "settings", DEFAULTS_SETTING, "curves") or {}
    galerkin = _get(rg, "summary", "galerkin") or {}
    surr, splits = sb.get("surrogate", {}), _get(ss, "models", SPLITS_MODEL) or {}
    disc = dd.get("summary", {})
    return {
        "fom.curves_scored": len(curves),
        "fom.curves_within_limits": sum(bool(c.get("within_limits")) for c in curves.values()),
        "fom.force_error_max_pct": max((c["force_error_max_pct"] for c in curves.values()), default=None),
        "fom.volume_zp_error_max_pp": max((c["volume_zp_error_max_pp"] for c in curves.values()), default=None),
        "fom.cpu_ratio_defaults_to_accurate_coarse": _get(speed, "cpu_ratios",
                                                          "defaults (this tree) / accurate-coarse (baseline)"),
        "dataset.samples_per_hour_1": ct.get("samples_per_hour_1"), "dataset.samples_per_hour_2": ct.get("samples_per_hour_2"),
        "dataset.parallel_efficiency_2": ct.get("parallel_efficiency_2"),
        "rom.galerkin.force_error_max": galerkin.get("force_error_max"),
        "rom.galerkin.volume_zp_error_pp": galerkin.get("volume_zp_error_pp"),
        "rom.galerkin.speedup": galerkin.get("speedup_mean"),
        "surrogate.force_nrmse": surr.get("force_nrmse"), "surrogate.gp_force_nrmse": surr.get("gp_force_nrmse"),
        "surrogate.force_max_error": surr.get("force_max_error"),
        "surrogate.volume_zp_max_error_pp": surr.get("volume_zp_max_error_pp"),
        "surrogate.gp_volume_zp_max_error_pp": surr.get("gp_volume_zp_max_error_pp"),
        "surrogate.accurate.held_out_above_0.3pp": sum(_get(splits, s, "above_goal") or 0 for s in ("validation", "test")),
        "surrogate.accurate.volume_zp_max_pp": max((_get(splits, s, "volume_zp_max_pp") or 0.0
                                                    for s in ("validation", "test")), default=None),
        "surrogate.seconds_one_prediction": _get(st, "surrogate", "seconds_one_prediction_4_protocols_with_spread"),
        "surrogate.seconds_10000_predictions": _get(st, "surrogate", "seconds_10000_predictions"),
        "history.seconds_one": _get(ht, "one_history", "seconds_median"),
        "history.seconds_10000": _get(ht, "many_histories", "seconds"),
        "calibration.fom_r2_force": _get(cb, "surrogate_workflow", "fom_r2_force"),
        "calibration.seconds": cb.get("calibration.seconds"),
        "discrepancy.cases": disc.get("cases"),
        "discrepancy.effects_above_limit_named_rate": disc.get("effects_above_limit_named_rate"),
        "discrepancy.controls_and_decoys_claimed_rate": disc.get("controls_and_decoys_claimed_rate"),
        "discrepancy.seconds_per_case_median": disc.get("seconds_per_case_median"),
        "discrepancy.seconds_per_case_max": disc.get("seconds_per_case_max"),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reuse", action="store_true", help="run nothing: collect the sub-benchmarks' committed files")
    ap.add_argument("--skip", default="", help=f"comma-separated of {', '.join(SOURCES)} not to run")
    ap.add_argument("--out", default=str(HERE / "results.json"))
    a = ap.parse_args(argv)
    skip = set(filter(None, a.skip.split(",")))
    unknown = skip - set(SOURCES)
    if unknown:
        ap.error(f"--skip: unknown {', '.join(sorted(unknown))}; allowed: {', '.join(SOURCES)}")
    ran = {}
    for name, (_, cmd) in SOURCES.items():
        if a.reuse or name in skip:
            continue
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=ROOT)
        ran[name] = time.perf_counter() - t0

    def load(name):
        p = HERE / SOURCES[name][0]
        return json.loads(p.read_text()) if p.exists() else {}

    res = {"ran_now_seconds": ran, "reused": sorted(set(SOURCES) - set(ran)),
           "sources": {n: f"benchmarks/{f}" for n, (f, _) in SOURCES.items()}, **collect(load)}
    provenance.write(res, a.out, argv)
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
