"""Calibration speed: the surrogate search with uncertainty against the same local search
with the FOM (coarse mesh) in the loop, from the same start, measured in one run.

Run: python benchmarks/calibration_benchmark.py [--surrogate datasets/reference/surrogate.npz]
         [--fom-evals 60] [--out benchmarks/calibration_benchmark.json]
Data: one virtual oocyte (compression relaxation, no specimen scatter, 0.2 uN noise)
synthesised by the FOM at oomech.pipeline.TRUTH. Both local searches are bounded least
squares in the surrogate box's unit coordinates from its centre; the surrogate also runs
the full workflow (differential evolution, multi-start, Laplace, member spread, profiles).
"""
from __future__ import annotations

import argparse
import json
import logging
import time

import numpy as np

from oomech import provenance


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--surrogate", default="datasets/reference/surrogate.npz")
    ap.add_argument("--fom-evals", type=int, default=60, help="budget of FOM-in-the-loop residual evaluations")
    ap.add_argument("--out", default="benchmarks/calibration_benchmark.json")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)

    from oomech.calibration import models, objective, search, targets, workflow
    from oomech.datasets import synth
    from oomech.fom.parameters import Parameters
    from oomech.pipeline import TRUTH
    from oomech.surrogate import modelfile

    sur = modelfile.load(a.surrogate)
    spec = synth.SynthSpec(n_specimens=1, case="compression", protocol="relaxation", mesh="coarse", seed=5,
                           scatter=(), D_sd=0.0, t_zp_sd=0.0, force_noise_uN=0.2)
    meas, _ = synth.generate(spec, truth=Parameters(TRUTH))
    tg = [targets.from_measurement(meas)]
    ob = objective.Objective()
    t0 = time.perf_counter()
    full = workflow.run(sur, tg, verify="none")
    t_full = time.perf_counter() - t0
    space = full.space
    u0 = np.zeros(space.dim)
    sm = models.SurrogateModel(sur, tg, space)
    t0 = time.perf_counter()
    r_s = search.least_squares_from(sm, ob, u0)
    t_sl = time.perf_counter() - t0
    fm = models.FomModel(sur.box, tg, space, mesh="coarse")
    t0 = time.perf_counter()
    r_f = search.least_squares_from(fm, ob, u0, diff_step=1e-3, max_nfev=max(1, a.fom_evals // (space.dim + 1)))
    t_fl = time.perf_counter() - t0

    def rel(vals):
        return {k: float(vals[k] / TRUTH[k] - 1.0) for k in vals}
    fom_at_sur = models.FomModel(sur.box, tg, space, mesh="coarse").predict(full.fit.u[None, :])
    res = {"truth": TRUTH,
           "surrogate_workflow": {"seconds": t_full, "seconds_search": full.seconds["search"],
                                  "seconds_uncertainty": full.seconds["uncertainty"], "evaluations": full.fit.n_evals,
                                  "objective": full.fit.objective, "relative_error": rel(full.fit.values),
                                  "status": {e.name: e.status for e in full.estimates},
                                  "sd_log": {e.name: e.sd_log for e in full.estimates},
                                  "fom_objective_at_optimum": ob.value(tg, [{q: v[0] for q, v in p.items()} for p in fom_at_sur]),
                                  "fom_r2_force": objective.fit_quality(tg, [{q: v[0] for q, v in p.items()} for p in fom_at_sur])[tg[0].tag]["r2_force"],
                                  "fom_r2_volume_zp": objective.fit_quality(tg, [{q: v[0] for q, v in p.items()} for p in fom_at_sur])[tg[0].tag]["r2_volume_zp"]},
           "surrogate_local": {"seconds": t_sl, "evaluations": int(r_s.nfev), "objective": float(np.sum(r_s.fun ** 2)),
                               "relative_error": rel(space.values(r_s.x))},
           "fom_local": {"seconds": t_fl, "fom_runs": fm.n_evals, "objective": float(np.sum(r_f.fun ** 2)),
                         "relative_error": rel(space.values(r_f.x)), "status": int(r_f.status)},
           }
    res["speedup_local"] = t_fl / t_sl
    res["calibration.seconds"] = t_full
    provenance.write(json.loads(json.dumps(res)), a.out)
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
