"""What makes the sharp points of the ZP volume curves: the drained surface, the mesh or the fibres?

The surrogate's largest ZP errors sit at the sharpest points of the FOM curves, away from
the protocol's breakpoints (benchmarks/surrogate_zp_errors.py). Three causes are possible:
the drained outer surface switching to sealed vertex by vertex as the contact grows, the
coarse mesh resolving a smooth process in element-sized events, or a sharp process in the
paper's model itself. For the held-out samples where the committed surrogate errs most,
this reruns the campaign's FOM run (fixed step grid, solver table) and three variants:

* ``never_sealed``: the outer surface drains everywhere, also in contact (no switch);
* ``default_mesh``: the same run on the default mesh (4x the elements);
* ``beta=B``: the fibre viscosity's stretch sensitivity beta set to B (``--betas``; 0 takes
  away the self-acceleration of the fibre relaxation, Gamma ~ exp(-beta (1/s - 1)));
* ``N=K``: K fibre families instead of the paper's 32 (``--families``), with nu scaled by
  32 / K: Eq. 12's rate carries 1 / (N nu), so N nu fixed keeps the fibre viscosity and
  changes only the quadrature of the fibre distribution (a burst that is one family's
  event shrinks like 1 / N).

For each run: the sharpest point of the ZP curve on the campaign's grid more than 3 points
from a breakpoint (largest |V[j-1] - 2 V[j] + V[j+1]|, pp) and its time, and the median
|second difference| (the smooth background). A cause is the variant whose sharp point
falls to the background.

    python benchmarks/zp_kinks.py --out benchmarks/zp_kinks.json
"""
from __future__ import annotations

import argparse
import contextlib
import logging
import time

import numpy as np

from oomech import provenance

log = logging.getLogger("zp_kinks")



@contextlib.contextmanager
def never_sealed():
    """The FOM with its outer surface drained everywhere (a diagnostic, not a model option)."""
    from oomech.fom import problem

    orig = problem.CellProblem.contact_status
    problem.CellProblem.contact_status = lambda self, x, time: np.zeros(self.surface_vertices.size, bool)
    try:
        yield
    finally:
        problem.CellProblem.contact_status = orig


def second_differences(V, breakpoints, margin=3):
    """|V[j-1] - 2 V[j] + V[j+1]| in pp at j = 1 .. n-2, -1 within ``margin`` points of a breakpoint."""
    d2 = 100.0 * np.abs(np.diff(V, 2))
    j = np.arange(1, V.size - 1)
    bp = np.asarray(breakpoints)
    away = np.array([np.min(np.abs(bp - jj)) > margin for jj in j])
    return np.where(away, d2, -1.0)


def sharpest(t, V, breakpoints, top=3):
    """The ``top`` (at most) sharpest points away from the breakpoints: (times, |d2| in pp),
    and the median |d2| (pp) of the curve."""
    d2 = second_differences(V, breakpoints)
    k = np.argsort(d2)[::-1][:top]
    k = k[d2[k] >= 0.0]                 # fewer than ``top`` points may lie away from the breakpoints
    return t[k + 1], d2[k], float(np.median(100.0 * np.abs(np.diff(V, 2))))


def run(spec, task, values, mesh=None, seal=True):
    from oomech.datasets import grid
    from oomech.fom import mesh as mesh_mod
    from oomech.fom.parameters import Parameters
    from oomech.fom.simulate import simulate

    v = dict(values)
    geo = mesh_mod.Geometry(v.pop("D"), v.pop("t_zp"))
    ps = spec.protocols[task.protocol]
    prot = ps.build(geo.D)
    t_out = grid.times(prot, spec.grid_nodes(ps))
    t0 = time.perf_counter()
    with (contextlib.nullcontext() if seal else never_sealed()):
        ds = simulate(task.case, prot, Parameters(v), mesh=mesh or spec.mesh, geometry=geo,
                      solver=dict(spec.solver), step_times=spec.step_times(ps, prot))
    if ds.attrs["status"] != "ok":
        raise RuntimeError(f"run failed: {ds.attrs['reason']}")
    V = np.interp(t_out, ds.step_time.values, ds.volume_zp_step.values)
    F = np.interp(t_out, ds.step_time.values, ds.force_step.values)
    return t_out, V, F, time.perf_counter() - t0


def main(argv=None):
    from oomech.datasets import campaign, grid, store
    from oomech.datasets import spec as spec_mod
    from oomech.fom.parameters import SPECS
    from oomech.surrogate import curves, modelfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default="datasets/reference/gridded/spec.toml")
    ap.add_argument("--campaign", default="datasets/reference/gridded/run/campaign.nc")
    ap.add_argument("--model", default="datasets/reference/gridded/surrogate.npz")
    ap.add_argument("--protocol", default="compression_relaxation", help="case_protocol block of the curves")
    ap.add_argument("--top", type=int, default=2, help="this many test samples, largest surrogate ZP error first")
    ap.add_argument("--betas", type=float, nargs="*", default=[-100.0, 0.0], help="beta of the 'beta=B' variants")
    ap.add_argument("--families", type=int, nargs="*", default=[128],
                    help="N of the 'N=K' variants (nu scaled by 32 / K, so N nu is kept)")
    ap.add_argument("--out", default="benchmarks/zp_kinks.json")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")

    spec = spec_mod.load(a.spec)
    cs = curves.from_campaign(store.open_campaign(a.campaign))
    model = modelfile.load(a.model)
    te = cs.where("test")
    key = (a.protocol, "volume_zp")
    if key not in te.blocks:
        raise SystemExit(f"--protocol: no block {a.protocol!r}; have {sorted({k[0] for k in te.blocks})}")
    pred = model.predict(te.X, spread=False, check=False)[key]
    E = 100.0 * np.abs(pred - te.blocks[key])
    case, label = a.protocol.split("_", 1)
    pidx = [p.label for p in spec.protocols].index(label)
    bps = grid.breakpoint_index(spec.grid_nodes(spec.protocols[pidx]))
    out = {"spec": a.spec, "model": a.model, "protocol": a.protocol, "beta_variants": a.betas,
           "family_variants": a.families,
           "samples": []}
    for i in np.argsort(E.max(axis=1))[::-1][:a.top]:
        sample = int(te.sample[i])
        task = next(t for t in campaign.tasks(spec) if t.sample == sample and t.case == case and t.protocol == pidx)
        values = dict(spec.fixed) | dict(task.values)
        n_paper = int(values.get("N", SPECS["N"].default))     # the campaign's fibre families
        row = {"sample": sample, "beta": float(values["beta"]),
               "surrogate_max_error_pp": float(E[i].max()),
               "surrogate_max_error_time_s": None, "runs": {}}
        base = None
        variants = [("campaign", values, {}), ("never_sealed", values, {"seal": False}),
                    ("default_mesh", values, {"mesh": "default"})] \
            + [(f"beta={b:g}", values | {"beta": b}, {}) for b in a.betas] \
            + [(f"N={k}", values | {"N": k, "nu": values["nu"] * n_paper / k}, {}) for k in a.families]
        for name, vals, kw in variants:
            t, V, F, sec = run(spec, task, vals, **kw)
            ts, d2s, med = sharpest(t, V, bps)
            r = {"sharpest_pp": [float(v) for v in d2s], "sharpest_time_s": [float(v) for v in ts],
                 "median_pp": med, "seconds": sec}
            d2_all = second_differences(V, bps)
            if base is None:
                base = (V, F)
                j_base = np.searchsorted(t, ts) - 1        # the campaign run's sharp points
                row["campaign_sharp_times_s"] = [float(v) for v in ts]
            # this run's |d2| where the campaign run is sharpest: does the feature go away?
            r["at_campaign_sharp_points_pp"] = [float(d2_all[j]) for j in j_base]
            if name == "campaign":
                row["surrogate_max_error_time_s"] = float(t[int(E[i].argmax())])
                r["vs_committed_curve_pp"] = float(100.0 * np.abs(V - te.blocks[key][i]).max())
            else:
                r["zp_change_vs_campaign_pp"] = float(100.0 * np.abs(V - base[0]).max())
                r["force_change_vs_campaign"] = float(np.abs(F - base[1]).max() / np.abs(base[1]).max())
            row["runs"][name] = r
            log.info("sample %d %s: sharpest %s pp at t = %s s (median %.4f pp); at the campaign's sharp "
                     "points %s pp; %.0f s", sample, name, np.round(d2s, 3), np.round(ts, 2), med,
                     np.round(r["at_campaign_sharp_points_pp"], 3), sec)
        out["samples"].append(row)
    provenance.write(out, a.out)


if __name__ == "__main__":
    main()
