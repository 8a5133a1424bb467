"""Time-discretisation error of the FOM against the cost of the step control, one run.

For each case x protocol on the coarse mesh: a reference (8 fibre sub-steps and the
local-error control at a tight tolerance, then every step bisected), the default
integration, the local-error control at a few tolerances (``Stepping(force_tol=...,
volume_tol=...)``), the fibre update in 8 sub-steps (``tolerances.viscous_substeps``) on
the default steps, and both together (``solver.ACCURATE``). Writes, per setting: steps,
wall time, force RMS / max error (uN) and ZP volume max error (pp) against the reference,
and the cost and error ratios to the default.

    python benchmarks/time_error.py --out benchmarks/time_error.json
"""
from __future__ import annotations

import argparse
import logging
import time

import numpy as np

from oomech import provenance

log = logging.getLogger("time_error")


def _run(case, protocol, stepping=None, step_times=None, substeps=1):
    from oomech import tolerances
    from oomech.fom.simulate import simulate
    t0 = time.perf_counter()
    with tolerances.override(viscous_substeps=substeps):
        ds = simulate(case, protocol, mesh="coarse", stepping=stepping, step_times=step_times)
    return ds, time.perf_counter() - t0


def _errors(ds, ref) -> dict:
    t = ref.time.values
    dF = np.interp(t, ds.time.values, ds.force.values) - ref.force.values
    dV = np.interp(t, ds.time.values, ds.volume_zp.values) - ref.volume_zp.values
    return {"force_error_rms_uN": float(np.sqrt(np.mean(dF ** 2))), "force_error_max_uN": float(np.max(np.abs(dF))),
            "time_of_force_error_max_s": float(t[int(np.argmax(np.abs(dF)))]),
            "volume_zp_error_max_pp": float(100 * np.max(np.abs(dV))), "force_peak_uN": float(np.max(np.abs(ref.force.values)))}


def main(argv=None):
    from oomech.fom.solver import ACCURATE, Stepping, bisected

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/time_error.json")
    ap.add_argument("--cases", default="compression:relaxation,compression:cyclic")
    ap.add_argument("--tolerances", default="0.2,0.05", help="force_tol values (uN); volume_tol = force_tol * 1e-3")
    ap.add_argument("--reference-tol", type=float, default=0.02, help="force_tol of the reference (uN)")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    out = {"mesh": "coarse", "cases": {}}
    tols = [float(x) for x in a.tolerances.split(",") if x]
    for item in a.cases.split(","):
        case, prot = item.split(":")
        log.info("%s %s: reference", case, prot)
        m_ref = 8
        r, t_ref = _run(case, prot, Stepping(force_tol=a.reference_tol, volume_tol=a.reference_tol * 1e-3,
                                             dt_hold_initial=1e-4), substeps=m_ref)
        ref, t_ref2 = _run(case, prot, step_times=bisected(r.step_time.values[1:]), substeps=m_ref)
        res = {"reference": {"steps": int(ref.step_time.size - 1), "seconds": t_ref + t_ref2,
                             "force_tol": a.reference_tol, "viscous_substeps": m_ref, "bisected": True,
                             "difference_to_unbisected": _errors(r, ref)}}
        acc = dict(ACCURATE)
        m_acc = acc.pop("viscous_substeps")
        settings = [("default", Stepping(), 1)] \
            + [(f"force_tol={x:g}", Stepping(force_tol=x, volume_tol=x * 1e-3), 1) for x in tols] \
            + [(f"substeps={m_acc}", Stepping(), m_acc), ("accurate", Stepping(**acc), m_acc)]
        for name, st, m in settings:
            log.info("%s %s: %s", case, prot, name)
            ds, sec = _run(case, prot, st, substeps=m)
            res[name] = {"steps": int(ds.step_time.size - 1), "seconds": sec, "status": ds.attrs["status"],
                         "viscous_substeps": m, "force_tol": st.force_tol, "volume_tol": st.volume_tol} | _errors(ds, ref)
        d = res["default"]
        for name, *_ in settings[1:]:
            res[name]["cost_ratio_to_default"] = res[name]["seconds"] / d["seconds"]
            res[name]["force_rms_error_ratio_to_default"] = res[name]["force_error_rms_uN"] / d["force_error_rms_uN"]
        out["cases"][f"{case}_{prot}"] = res
    provenance.write(out, a.out)
    log.info("wrote %s", a.out)


if __name__ == "__main__":
    main()
