"""One command for the benchmarks: runs each one (or reuses its JSON with --reuse) and
writes benchmarks/results.json with the keys other tools read.

Run: python benchmarks/run_all.py [--reuse] [--skip discrepancy,...]
Sub-benchmarks (each writes its own JSON beside this file): fom_speed (coarse, default),
campaign_throughput, surrogate_benchmark (reference campaign), surrogate_spread (the committed
model's ensemble spread against its errors), calibration_benchmark,
discrepancy_drawn (the drawn blind benchmark, about 3 h), and the ROM's held-out metrics and online time (from its model file,
timed here against one FOM run of the same protocol).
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
COMMANDS = {
    "fom_speed": [sys.executable, str(HERE / "fom_speed.py"), "--out", str(HERE / "fom_speed.json")],
    "campaign_throughput": [sys.executable, str(HERE / "campaign_throughput.py"), "--out", str(HERE / "campaign_throughput.json")],
    "surrogate_benchmark": [sys.executable, str(HERE / "surrogate_benchmark.py"), "datasets/reference/run/campaign.nc",
                            "--out", str(HERE / "surrogate_benchmark.json")],
    "surrogate_spread": [sys.executable, str(HERE / "surrogate_spread.py"), "--out", str(HERE / "surrogate_spread.json")],
    "calibration_benchmark": [sys.executable, str(HERE / "calibration_benchmark.py"), "--fom-evals", "28",
                              "--out", str(HERE / "calibration_benchmark.json")],
    "discrepancy_drawn": [sys.executable, str(HERE / "discrepancy_drawn.py"), "--out", str(HERE / "discrepancy_drawn.json")],
    "rom_galerkin": [sys.executable, str(HERE / "rom_galerkin.py"), "--out", str(HERE / "rom_galerkin.json")],
}


def rom_numbers():
    from oomech.fom.simulate import simulate
    from oomech.pipeline import rom_summary
    rom = rom_summary()
    if "seconds_online_with_fields" not in rom:
        return {}
    t0 = time.perf_counter()
    simulate("compression", "relaxation", None, mesh="coarse")
    fom = time.perf_counter() - t0
    online = rom["seconds_online_with_fields"]
    test = rom["test"]
    return {"kind": "POD regression (RBF)", "online_seconds": online, "fom_seconds": fom,
            "speedup": fom / online, "force_error_max": test.get("force_max_error"),
            "force_nrmse": test.get("force_nrmse"), "volume_zp_max_error_pp": test.get("volume_zp_max_error_pp")}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--reuse", action="store_true", help="use the sub-benchmarks' existing JSON files")
    ap.add_argument("--skip", default="", help="comma-separated sub-benchmarks not to run")
    ap.add_argument("--out", default=str(HERE / "results.json"))
    a = ap.parse_args(argv)
    skip = set(filter(None, a.skip.split(",")))
    ran = {}
    for name, cmd in COMMANDS.items():
        if a.reuse or name in skip:
            continue
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=ROOT)
        ran[name] = time.perf_counter() - t0

    def load(name):
        p = HERE / f"{name}.json"
        return json.loads(p.read_text()) if p.exists() else {}
    fs, ct, sb, cb, db, rg, ss = (load(n) for n in ("fom_speed", "campaign_throughput", "surrogate_benchmark",
                                                    "calibration_benchmark", "discrepancy_drawn", "rom_galerkin",
                                                    "surrogate_spread"))
    spread = ss.get("splits", {}).get("test", {})
    rom = rom_numbers()

    def ecsw(unit):       # element sampling was the only one (key "ecsw") before point sampling
        summ = rg.get("summary", {})
        return summ.get(f"ecsw_{unit}", summ.get("ecsw", {}) if unit == "element" else {})
    rel = fs.get("relaxation", {})
    s = sb.get("surrogate", {})
    res = {
        "ran_now_seconds": ran, "reused": sorted(set(COMMANDS) - set(ran)),
        "fom.seconds_relaxation_coarse": rel.get("coarse", {}).get("wall_time_s"),
        "fom.seconds_relaxation_default": rel.get("default", {}).get("wall_time_s"),
        "rom.speedup": rom.get("speedup"), "rom.force_error_max": rom.get("force_error_max"), "rom": rom,
        "rom.galerkin.force_error_max": rg.get("summary", {}).get("galerkin", {}).get("force_error_max"),
        "rom.galerkin.volume_zp_error_pp": rg.get("summary", {}).get("galerkin", {}).get("volume_zp_error_pp"),
        "rom.galerkin.speedup": rg.get("summary", {}).get("galerkin", {}).get("speedup_mean"),
        "rom.ecsw.force_error_max": ecsw("element").get("force_error_max"),
        "rom.ecsw.speedup": ecsw("element").get("speedup_mean"),
        "rom.ecsw_points.force_error_max": ecsw("point").get("force_error_max"),
        "rom.ecsw_points.speedup": ecsw("point").get("speedup_mean"),
        "surrogate.force_nrmse": s.get("force_nrmse"), "surrogate.gp_force_nrmse": s.get("gp_force_nrmse"),
        "surrogate.speedup": s.get("speedup"), "surrogate.volume_zp_max_error_pp": s.get("volume_zp_max_error_pp"),
        # RMS of error / ensemble spread on the test split (1: the spread is the error's size)
        "surrogate.spread_rms_z_force": spread.get("force", {}).get("rms_z"),
        "surrogate.spread_rms_z_volume_zp": spread.get("volume_zp", {}).get("rms_z"),
        "calibration.fom_r2_force": cb.get("surrogate_workflow", {}).get("fom_r2_force"),
        "calibration.seconds": cb.get("calibration.seconds"),
        "calibration.speedup_local_vs_fom": cb.get("speedup_local"),
        "discrepancy.effects_named_rate": db.get("summary", {}).get("effects_named_rate"),
        "discrepancy.controls_and_decoys_claimed_rate": db.get("summary", {}).get("controls_and_decoys_claimed_rate"),
        "dataset.samples_per_hour_1": ct.get("samples_per_hour_1"), "dataset.samples_per_hour_2": ct.get("samples_per_hour_2"),
        "dataset.parallel_efficiency_2": ct.get("parallel_efficiency_2"),
    }
    provenance.write(res, a.out)
    print(json.dumps({k: v for k, v in res.items() if k != "rom"}, indent=1))


if __name__ == "__main__":
    main()
