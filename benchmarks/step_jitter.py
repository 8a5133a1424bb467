"""Smoothness of FOM curves in the parameters: adaptive step control against a step grid.

A surrogate learns a map from parameters to curves; whatever of that map is not smooth
it cannot learn and shows up as its error floor. The adaptive step control chooses its
steps from Newton counts and local-error estimates, so a small change of the parameters
can move the step sequence and with it the time-discretisation error. This measures it
on one sample of a campaign (coarse mesh, the campaign's grid and [solver] table): the
symmetric second difference Y(p + h d) - 2 Y(p) + Y(p - h d) over a few random unit
directions d in log-parameter space. For a smooth map it is O(h^2), far below the first
difference Y(p + h d) - Y(p - h d); a jump of the step sequence makes it O(time error).
Also the time-discretisation error of each setting against a reference on the output grid
with every interval split in 4 (``grid.refine``).

    python benchmarks/step_jitter.py --out benchmarks/step_jitter.json
"""
from __future__ import annotations

import argparse
import logging
import time

import numpy as np

from oomech import provenance

log = logging.getLogger("step_jitter")


def _curves(spec, task, values, steps):
    from oomech.datasets import grid
    from oomech.fom import mesh as mesh_mod
    from oomech.fom.parameters import Parameters
    from oomech.fom.simulate import simulate

    v = dict(spec.fixed) | dict(values)
    geo = mesh_mod.Geometry(v.pop("D"), v.pop("t_zp"))
    ps = spec.protocols[task.protocol]
    prot = ps.build(geo.D)
    t_out = grid.times(prot, spec.grid_nodes(ps))
    if steps == "reference":
        steps = grid.refine(t_out, 4)
    elif steps:
        steps = grid.times(prot, grid.unit_nodes(ps.build(spec.reference_D), spec.grid_rule(**steps)))
    else:
        steps = None
    t0 = time.perf_counter()
    ds = simulate(task.case, prot, Parameters(v), mesh=spec.mesh, geometry=geo, solver=dict(spec.solver),
                  step_times=steps)
    sec = time.perf_counter() - t0
    if ds.attrs["status"] != "ok":
        raise RuntimeError(f"run failed: {ds.attrs['reason']}")
    ts = ds.step_time.values
    return {"force": np.interp(t_out, ts, ds.force_step.values),
            "volume_zp": np.interp(t_out, ts, ds.volume_zp_step.values),
            "outflow_zp": np.interp(t_out, ts, ds.outflow_zp_step.values)}, sec, int(ts.size - 1)


def sample_arguments(ap, spec):
    """The options that pick one run of a campaign (also used by seal_jumps.py)."""
    ap.add_argument("--spec", default=spec)
    ap.add_argument("--sample", type=int, default=0)
    ap.add_argument("--case", default="compression")
    ap.add_argument("--protocol", type=int, default=0, help="index into the spec's protocols")


def sample_task(a):
    """(spec, task) of the options of :func:`sample_arguments`."""
    from oomech.datasets import campaign
    from oomech.datasets import spec as spec_mod
    spec = spec_mod.load(a.spec)
    return spec, next(t for t in campaign.tasks(spec) if t.sample == a.sample and t.case == a.case
                      and t.protocol == a.protocol)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/step_jitter.json")
    sample_arguments(ap, "datasets/reference/substepped/spec.toml")
    ap.add_argument("--steps", default="adaptive;min_points=80,hold_points=120,hold_first=0.025",
                    help="settings separated by ';': 'adaptive' (the control of [solver]) or a [steps] "
                         "rule as key=value pairs (keys left out: the output grid's)")
    ap.add_argument("--directions", type=int, default=3)
    ap.add_argument("--h", type=float, default=1e-3, help="step in log-parameter space")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    spec, task = sample_task(a)
    base = dict(task.values)
    names = sorted(base)
    rng = np.random.default_rng(0)
    dirs = rng.standard_normal((a.directions, len(names)))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    out = {"spec": a.spec, "spec_hash": spec.hash,
           "sample": a.sample, "case": a.case, "protocol": spec.protocols[a.protocol].label, "h": a.h,
           "solver": dict(spec.solver), "settings": {}}
    log.info("reference: the output grid, every interval in 4 steps")
    ref, ref_sec, ref_steps = _curves(spec, task, base, "reference")
    out["reference"] = {"steps": ref_steps, "seconds": ref_sec, "rule": "output grid, every interval in 4"}
    peak = float(np.max(np.abs(ref["force"])))
    for name in a.steps.split(";"):
        g = {} if name == "adaptive" else {k: (int(v) if k.endswith("points") else float(v))
                                           for k, v in (kv.split("=") for kv in name.split(","))}
        log.info("%s: base", name)
        y0, sec, steps = _curves(spec, task, base, g)
        second = {"force": [], "volume_zp": []}
        first = {"force": [], "volume_zp": []}
        for i, d in enumerate(dirs):
            ys = []
            for sgn in (1, -1):
                log.info("%s: direction %d/%d, %+d h", name, i + 1, len(dirs), sgn)
                vals = {n: base[n] * float(np.exp(sgn * a.h * d[j])) for j, n in enumerate(names)}
                ys.append(_curves(spec, task, vals, g)[0])
            for q, scale in (("force", 100.0 / peak), ("volume_zp", 100.0)):
                second[q].append(float(scale * np.max(np.abs(ys[0][q] - 2 * y0[q] + ys[1][q]))))
                first[q].append(float(scale * np.max(np.abs(ys[0][q] - ys[1][q]))))
        out["settings"][name] = {
            "rule": g or "adaptive", "steps": steps, "seconds": sec,
            "force_second_difference_max_percent_of_peak": max(second["force"]),
            "force_first_difference_max_percent_of_peak": max(first["force"]),
            "volume_zp_second_difference_max_pp": max(second["volume_zp"]),
            "volume_zp_first_difference_max_pp": max(first["volume_zp"]),
            "force_time_error_max_percent_of_peak": float(100 * np.max(np.abs(y0["force"] - ref["force"])) / peak),
            "volume_zp_time_error_max_pp": float(100 * np.max(np.abs(y0["volume_zp"] - ref["volume_zp"])))}
        log.info("%s: %s", name, out["settings"][name])
    provenance.write(out, a.out)
    log.info("wrote %s", a.out)


if __name__ == "__main__":
    main()
