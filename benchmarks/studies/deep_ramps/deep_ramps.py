"""Study (2026-12-22): how deep a compression does the FOM converge to?

Ramps at the paper's 5.25 um/s to delta = 0.65 ... 0.85 (no hold), coarse mesh, default
integration, compression and indentation: status, time reached, peak force. The answer
sets calibration.route.MAX_DELTA, the deepest protocol a calibration runs the FOM on.

    python benchmarks/studies/deep_ramps/deep_ramps.py --out benchmarks/studies/deep_ramps/deep_ramps.json
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from oomech import provenance

RATE_UM_S = 5.25
D_UM = 142.71


def main(argv=None):
    from oomech.fom.simulate import simulate

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--deltas", default="0.65,0.7,0.75,0.8,0.85")
    ap.add_argument("--out", default="benchmarks/studies/deep_ramps/deep_ramps.json")
    a = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for case in ("compression", "indentation"):
            for d in (float(x) for x in a.deltas.split(",")):
                f = Path(tmp) / f"ramp_{d:g}.txt"
                f.write_text(f"0 0\n{d * D_UM / RATE_UM_S:.6g} {d:g}\n")
                ds = simulate(case, str(f), mesh="coarse", max_wall=600)
                rows.append({"case": case, "delta": d, "status": ds.attrs["status"], "reason": ds.attrs["reason"],
                             "time_reached_s": float(ds.step_time[-1]), "ramp_end_s": d * D_UM / RATE_UM_S,
                             "peak_force_uN": float(ds.force_step.max()), "steps": int(ds.attrs["n_steps"])})
                print(rows[-1], flush=True)
    provenance.write({"question": __doc__.splitlines()[0], "rate_um_s": RATE_UM_S, "D_um": D_UM,
                   "mesh": "coarse", "runs": rows}, a.out)


if __name__ == "__main__":
    main()
