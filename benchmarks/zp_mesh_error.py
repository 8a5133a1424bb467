"""How large the reference campaign's own mesh error is where the surrogate misses the ZP goal.

The gridded reference campaign runs the FOM on the coarse mesh. For the held-out samples
(validation and test) whose ZP volume error on one protocol (the ensemble mean against
the campaign curve, :mod:`oomech.surrogate.metrics`) is above the goal, and for as many
other held-out samples drawn at random (seeded), this reruns that protocol's campaign run
(fixed step grid, solver table) on finer meshes and compares the curves on the campaign's
grid: the largest ZP change coarse -> default and, for the first ``--fine`` samples of
each group, default -> fine. Where default -> fine is much smaller than coarse -> default,
the coarse -> default change estimates the campaign curve's discretisation error; it is
compared with the surrogate's error on the same curve, also at the point where the
surrogate errs most.

    python benchmarks/zp_mesh_error.py --model datasets/reference/gridded/surrogate_rwarp8.npz \
        --out benchmarks/zp_mesh_error.json
"""
from __future__ import annotations

import argparse
import logging
import os
import sys
import time

import numpy as np

from oomech import provenance

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))     # zp_kinks beside it
log = logging.getLogger("zp_mesh_error")


def job(spec_path: str, sample: int, case: str, pidx: int, mesh: str):
    """One campaign run of ``sample`` on ``mesh``: (times, ZP volume, force, seconds)."""
    import zp_kinks

    from oomech.datasets import campaign
    from oomech.datasets import spec as spec_mod
    spec = spec_mod.load(spec_path)
    task = next(t for t in campaign.tasks(spec) if t.sample == sample and t.case == case and t.protocol == pidx)
    return zp_kinks.run(spec, task, dict(spec.fixed) | dict(task.values), mesh=mesh)


def change(a, b) -> tuple:
    """Largest |a - b| in pp and its point."""
    d = 100.0 * np.abs(np.asarray(a) - np.asarray(b))
    j = int(d.argmax())
    return float(d[j]), j


def main(argv=None):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from oomech.datasets import spec as spec_mod
    from oomech.datasets import store
    from oomech.surrogate import curves, metrics, modelfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default="datasets/reference/gridded/spec.toml")
    ap.add_argument("--campaign", default="datasets/reference/gridded/run/campaign.nc")
    ap.add_argument("--model", default="datasets/reference/gridded/surrogate_rwarp8.npz")
    ap.add_argument("--protocol", default="compression_relaxation", help="case_protocol block of the curves")
    ap.add_argument("--goal", type=float, default=0.3, help="ZP volume max error goal, pp")
    ap.add_argument("--controls", type=int, default=None,
                    help="held-out samples below the goal to rerun too (default: as many as above)")
    ap.add_argument("--fine", type=int, default=2, help="samples of each group also run on the fine mesh")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="benchmarks/zp_mesh_error.json")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")

    spec = spec_mod.load(a.spec)
    cs = curves.from_campaign(store.open_campaign(a.campaign))
    model = modelfile.load(a.model)
    if model.meta.get("dataset_hash") != cs.spec_hash:
        raise SystemExit(f"--model: trained on dataset {model.meta.get('dataset_hash')}, not this campaign's {cs.spec_hash}")
    key = (a.protocol, "volume_zp")
    if key not in cs.blocks:
        raise SystemExit(f"--protocol: no block {a.protocol!r}; have {sorted({k[0] for k in cs.blocks})}")
    case, label = a.protocol.split("_", 1)
    pidx = [p.label for p in spec.protocols].index(label)
    held = np.flatnonzero((cs.split == "validation") | (cs.split == "test"))
    Y = cs.blocks[key][held]
    P = model.predict(cs.X[held], spread=False, check=False, precision="float64")[key]
    E = metrics.curve_errors(P, Y, "volume_zp")
    above = held[np.argsort(-E)][: int(np.sum(E > a.goal))]
    rest = held[E <= a.goal]
    n_ctrl = len(above) if a.controls is None else a.controls
    ctrl = np.sort(np.random.default_rng(a.seed).choice(rest, min(n_ctrl, rest.size), replace=False))
    row_of = {int(i): r for r, i in enumerate(held)}

    jobs = [(int(i), "default") for i in np.concatenate([above, ctrl])]
    jobs += [(int(i), "fine") for i in np.concatenate([above[: a.fine], ctrl[: a.fine]])]
    jobs += [(int(above[0] if above.size else ctrl[0]), "coarse")]        # the campaign curve reproduced
    log.info("%d samples above %.2f pp, %d controls; %d FOM runs on %d workers",
             above.size, a.goal, ctrl.size, len(jobs), a.workers)
    runs, t0 = {}, time.perf_counter()
    with ProcessPoolExecutor(a.workers, mp_context=mp.get_context("spawn")) as pool:
        fut = {pool.submit(job, a.spec, int(cs.sample[i]), case, pidx, mesh): (i, mesh) for i, mesh in jobs}
        for n, f in enumerate(as_completed(fut), 1):
            runs[fut[f]] = f.result()
            el = time.perf_counter() - t0
            log.info("%d/%d runs done (sample %d, %s mesh, %.0f s); %.0f s elapsed, ETA %.0f s", n, len(jobs),
                     int(cs.sample[fut[f][0]]), fut[f][1], runs[fut[f]][3], el, el / n * (len(jobs) - n))

    rows = []
    for group, idx in (("above_goal", above), ("control", ctrl)):
        for i in idx:
            r = row_of[int(i)]
            V = {"coarse": Y[r]} | {m: runs[(int(i), m)][1] for m in ("default", "fine") if (int(i), m) in runs}
            F = {m: runs[(int(i), m)][2] for m in ("default", "fine") if (int(i), m) in runs}
            j_s = int(np.argmax(np.abs(P[r] - Y[r])))
            cd, j_cd = change(V["coarse"], V["default"])
            row = {"group": group, "sample": int(cs.sample[i]), "split": str(cs.split[i]),
                   "surrogate_error_pp": float(E[r]), "surrogate_worst_point": j_s,
                   "coarse_default_pp": cd, "coarse_default_point": j_cd,
                   "coarse_default_at_surrogate_worst_pp": float(100.0 * abs(V["coarse"][j_s] - V["default"][j_s])),
                   "default_seconds": runs[(int(i), "default")][3]}
            if "fine" in V:
                row["default_fine_pp"], row["default_fine_point"] = change(V["default"], V["fine"])
                row["coarse_fine_pp"], _ = change(V["coarse"], V["fine"])
                row["force_default_fine"] = float(np.abs(F["default"] - F["fine"]).max() / np.abs(F["fine"]).max())
                row["fine_seconds"] = runs[(int(i), "fine")][3]
            if (int(i), "coarse") in runs:
                row["coarse_rerun_vs_campaign_pp"] = change(runs[(int(i), "coarse")][1], Y[r])[0]
            rows.append(row)
            log.info("sample %d (%s): surrogate %.3f pp at %d; coarse -> default %.3f pp at %d (%.3f at the "
                     "surrogate's worst point)%s", row["sample"], group, row["surrogate_error_pp"], j_s, cd, j_cd,
                     row["coarse_default_at_surrogate_worst_pp"],
                     f"; default -> fine {row['default_fine_pp']:.3f} pp" if "default_fine_pp" in row else "")

    def stats(g):
        rs = [r for r in rows if r["group"] == g]
        if not rs:
            return {}
        cd = np.array([r["coarse_default_pp"] for r in rs])
        se = np.array([r["surrogate_error_pp"] for r in rs])
        return {"samples": len(rs), "coarse_default_median_pp": float(np.median(cd)),
                "coarse_default_min_pp": float(cd.min()), "coarse_default_max_pp": float(cd.max()),
                "coarse_default_above_goal": int(np.sum(cd > a.goal)),
                "mesh_change_above_surrogate_error": int(np.sum(cd > se)),
                "surrogate_error_median_pp": float(np.median(se))}

    out = {"spec": a.spec, "campaign": a.campaign, "model": a.model, "protocol": a.protocol, "goal_pp": a.goal,
           "held_out": int(held.size), "seed": a.seed,
           "wall_s": time.perf_counter() - t0,
           "summary": {g: stats(g) for g in ("above_goal", "control")}, "samples": rows}
    provenance.write(out, a.out)
    log.info("summary: %s", out["summary"])


if __name__ == "__main__":
    main()
