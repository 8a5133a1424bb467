"""Mean-curve fit against per-specimen fits on the same virtual oocytes.

The paper fitted mean curves; for scattered specimens those estimate the parameters of the
mean curve, not the specimens' mean parameters. This calibrates one synthetic
measurement (``oomech synth`` output with its ``--record`` JSON, which holds each
specimen's drawn parameters) both ways on one surrogate, without FOM verification, and
writes each estimate next to the value it should find: the truth for the mean-curve fit
and the population centre, each specimen's own values for its fit.

    oomech pipeline --preset accurate --out /tmp/pacc      # its synth stage makes the data
    python benchmarks/population_fit.py --surrogate datasets/reference/gridded/surrogate.npz \\
        --data /tmp/pacc/synth/fit_compression_relaxation.nc \\
        --record /tmp/pacc/synth/record_compression_relaxation.json \\
        --out benchmarks/population_fit.json
"""
from __future__ import annotations

import argparse
import json
import logging
import time

import numpy as np

from oomech import provenance

log = logging.getLogger("population_fit")


def main(argv=None):
    from oomech.calibration import population, targets, workflow
    from oomech.surrogate import modelfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--surrogate", default="datasets/reference/gridded/surrogate.npz")
    ap.add_argument("--data", required=True, help="a measurement file of oomech synth")
    ap.add_argument("--record", required=True, help="its record JSON (the drawn specimens)")
    ap.add_argument("--out", default="benchmarks/population_fit.json")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    m = modelfile.load(a.surrogate)
    rec = json.loads(open(a.record).read())
    truth = rec["truth"]

    def own(k, name):
        return rec["specimens"][k].get(name, truth[name])

    t0 = time.perf_counter()
    mean_fit = workflow.run(m, [targets.load(a.data)], verify="none")
    t1 = time.perf_counter()
    pop = population.calibrate_specimens(m, targets.load_specimens(a.data), verify="none")
    t2 = time.perf_counter()
    idx = list(pop.indices)
    out = {"surrogate": a.surrogate, "data": a.data,
           "seconds": {"mean_curve": t1 - t0, "per_specimen": t2 - t1},
           "mean_curve": [{"name": e.name, "value": e.value, "interval95": list(e.interval), "status": e.status,
                           "truth": truth[e.name]} for e in mean_fit.estimates],
           "specimens": [{"index": k, "D": rec["specimens"][k]["D"], "t_zp": rec["specimens"][k]["t_zp"],
                          "estimates": [{"name": e.name, "value": e.value, "interval95": list(e.interval),
                                         "status": e.status, "own": own(k, e.name)} for e in r.estimates]}
                         for k, r in zip(idx, pop.specimens)],
           "skipped": [{"index": k, "reason": r} for k, r in pop.skipped],
           "population": [{"name": e.name, "centre": e.centre, "interval95": list(e.interval95),
                           "sd_between": e.sd_between, "sd_within": e.sd_within, "truth": truth[e.name],
                           "drawn_sd_log": float(np.std(np.log([own(k, e.name) for k in idx]), ddof=1))
                           if e.log_scale and len(idx) > 1 else None}
                          for e in pop.estimates]}
    provenance.write(out, a.out)
    for e in out["mean_curve"]:
        log.info("mean curve %-6s %.4g (truth %.4g) %s", e["name"], e["value"], e["truth"], e["status"])
    for sp in out["specimens"]:
        log.info("specimen %d: %s", sp["index"], ", ".join(f"{e['name']} {e['value']:.4g} (own {e['own']:.4g})"
                                                         for e in sp["estimates"]))
    log.info("wrote %s", a.out)


if __name__ == "__main__":
    main()
