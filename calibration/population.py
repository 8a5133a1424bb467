"""Per-specimen calibration and the population it implies.

The paper fitted the mean curves of n specimens. For a nonlinear response the parameters
of a mean curve are not the mean parameters of the specimens: in the main job the fit to
three scattered virtual oocytes puts k_ref at its box end although scatter-free curves
identify it (``tests/test_calibration.py``). Fitting every specimen at its own geometry
and pooling the estimates gives the population's centre and its between-specimen
scatter instead, the quantity an IVF study compares across groups.

Pooling (per parameter, on ln(value) for log-scale inputs): the centre is the mean of
the specimens' estimates, its standard error their sample sd over sqrt(n); the
between-specimen sd is the method-of-moments one, sqrt(max(var - mean(sd_i^2), 0)),
the spread of the estimates less their own estimation variance (zero when the
estimates scatter no more than their intervals explain).
"""
from __future__ import annotations

import dataclasses
import logging

import numpy as np
from scipy import stats

from oomech.calibration import workflow
from oomech.errors import InputError

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class PopulationEstimate:
    name: str
    log_scale: bool
    centre: float                 # geometric mean (log scale) or mean of the specimens' estimates
    se_centre: float              # sd of ln(value) (of value, linear) of the centre
    sd_between: float             # between-specimen sd of ln(value) (of value, linear)
    sd_within: float              # RMS of the specimens' own sd_log
    values: tuple                 # per specimen
    n_identifiable: int           # specimens whose estimate was 'identifiable'

    @property
    def interval95(self) -> tuple:
        """95 % interval of the centre (t quantile with n - 1 degrees of freedom)."""
        n = len(self.values)
        h = float(stats.t.ppf(0.975, max(n - 1, 1))) * self.se_centre
        c = np.log(self.centre) if self.log_scale else self.centre
        lo, hi = c - h, c + h
        return (float(np.exp(lo)), float(np.exp(hi))) if self.log_scale else (float(lo), float(hi))


@dataclasses.dataclass(frozen=True)
class Population:
    specimens: tuple              # one workflow.CalibrationResult per calibrated specimen
    estimates: tuple              # one PopulationEstimate per free parameter
    skipped: tuple = ()           # (index, reason) of specimens the model could not take
    indices: tuple = ()           # input index of each calibrated specimen


def pool(results) -> tuple:
    """Pool per-specimen calibrations (same free parameters) into population estimates."""
    results = list(results)
    if len(results) < 2:
        raise InputError("specimens", f"pooling needs at least 2 specimens, got {len(results)}")
    names = [e.name for e in results[0].estimates]
    for r in results[1:]:
        if [e.name for e in r.estimates] != names:
            raise InputError("specimens", "every specimen must be calibrated for the same free parameters")
    out = []
    for j, name in enumerate(names):
        es = [r.estimates[j] for r in results]
        lg = es[0].log_scale
        v = np.array([r.values[name] for r in results], float)
        x = np.log(v) if lg else v
        sd_i = np.array([e.sd_log for e in es], float)
        var = float(np.var(x, ddof=1))
        within = float(np.mean(sd_i ** 2))
        c = float(np.mean(x))
        out.append(PopulationEstimate(name, lg, float(np.exp(c)) if lg else c, float(np.sqrt(var / x.size)),
                                      float(np.sqrt(max(var - within, 0.0))), float(np.sqrt(within)),
                                      tuple(float(a) for a in v), sum(e.status == "identifiable" for e in es)))
    return tuple(out)


def calibrate_specimens(surrogate, targets, on_specimen=None, **run_kwargs) -> Population:
    """Calibrate each target (one specimen each, e.g. :func:`targets.specimens`) on its own
    with :func:`workflow.run` (``run_kwargs`` passed on) and pool the estimates. A
    specimen the surrogate cannot take (its geometry outside the training box) is
    skipped with the reason, logged and kept in :attr:`Population.skipped`. ``on_specimen``
    (done, total) is called after each specimen."""
    targets = list(targets)
    if len(targets) < 2:
        raise InputError("specimens", f"per-specimen calibration needs at least 2 specimens, got {len(targets)}")
    results, skipped, indices = [], [], []
    for k, t in enumerate(targets):
        try:
            results.append(workflow.run(surrogate, [t], **run_kwargs))
            indices.append(k)
        except InputError as exc:
            if exc.field != "data":
                raise
            skipped.append((k, str(exc)))
            log.warning("specimen %d/%d skipped: %s", k + 1, len(targets), exc)
        else:
            log.info("specimen %d/%d calibrated (D %.2f um, t_zp %.2f um)", k + 1, len(targets), t.D, t.t_zp)
        if on_specimen:
            on_specimen(k + 1, len(targets))
    if len(results) < 2:
        raise InputError("specimens", f"only {len(results)} of {len(targets)} specimens could be calibrated: "
                         + "; ".join(r for _, r in skipped))
    return Population(tuple(results), pool(results), tuple(skipped), tuple(indices))


def table(pop: Population) -> dict:
    """Plain-data summary (JSON-able) of a population calibration."""
    return {"n_specimens": len(pop.specimens), "skipped": [{"index": k, "reason": r} for k, r in pop.skipped],
            "estimates": [{"name": e.name, "centre": e.centre, "interval95": list(e.interval95),
                           "se_centre": e.se_centre, "sd_between": e.sd_between, "sd_within": e.sd_within,
                           "log_scale": e.log_scale, "values": list(e.values), "n_identifiable": e.n_identifiable}
                          for e in pop.estimates],
            "specimens": [{"index": k, "D": r.targets[0].D, "t_zp": r.targets[0].t_zp, "values": r.values,
                           "status": {e.name: e.status for e in r.estimates}}
                          for k, r in zip(pop.indices or range(len(pop.specimens)), pop.specimens)]}
