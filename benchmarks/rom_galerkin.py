"""Intrusive POD-Galerkin ROM (with and without ECSW) vs the FOM on held-out parameters.

Run: python benchmarks/rom_galerkin.py [--fields datasets/reference/substepped/fields] [--out benchmarks/rom_galerkin.json]
     [--case compression --protocol relaxation]   (the fields' load case and protocol)

Needs the field snapshots of a fields campaign (regenerate: oomech dataset generate
datasets/reference/substepped/fields.toml --out datasets/reference/substepped/fields
--workers 2, about 8 min on 2 cores; datasets/reference/fields.toml is the same design on
the FOM's default time integration). In one run:
the offline cost (basis, supremizers, ECSW training), then for every test sample the FOM
(on the snapshots' mesh and solver table), the plain Galerkin ROM and the hyper-reduced ones (ECSW on
elements and on quadrature points, trained on the same runs), each timed, with force
error max|dF|/max F and ZP volume error (pp) against the FOM on the FOM's steps; and the
error vs the number of modes (plain Galerkin, first test samples); error and speed-up vs
the number of sampled elements (ECSW tolerances from one training, first test samples).
"""
from __future__ import annotations

import argparse
import logging
import time

import numpy as np

from oomech import provenance


def errors(ds, ref):
    t = ref.step_time.values
    f = np.interp(t, ds.step_time.values, ds.force_step.values)
    v = np.interp(t, ds.step_time.values, ds.volume_zp_step.values)
    F = ref.force_step.values
    return {"force_error_max": float(np.max(np.abs(f - F)) / np.max(np.abs(F))),
            "volume_zp_error_pp": float(100 * np.max(np.abs(v - ref.volume_zp_step.values))),
            "peak_force_rel_error": float(abs(ds.force_step.max() - F.max()) / F.max())}


def main(argv=None):
    from oomech.fom import mesh as mesh_mod
    from oomech.fom import solver
    from oomech.fom.simulate import simulate
    from oomech.rom import galerkin, regression

    ap = argparse.ArgumentParser()
    ap.add_argument("--fields", default="datasets/reference/substepped/fields")
    ap.add_argument("--case", default="compression", help="load case of the snapshots (and of the runs)")
    ap.add_argument("--protocol", default="relaxation", help="protocol label of the snapshots (and of the runs)")
    ap.add_argument("--out", default="benchmarks/rom_galerkin.json")
    ap.add_argument("--energy", type=float, default=1e-10, help="POD energy left out")
    ap.add_argument("--max-modes", dest="max_modes", type=int, nargs=3, default=[60, 30, 10])
    ap.add_argument("--ecsw-tol", dest="ecsw_tol", type=float, default=1e-2)
    ap.add_argument("--ecsw-samples", dest="ecsw_samples", type=int, default=3)
    ap.add_argument("--sampling", nargs="+", choices=["element", "point"], default=["element", "point"],
                    help="ECSW sampling units compared (each trained on the same runs)")
    ap.add_argument("--tests", type=int, default=4)
    ap.add_argument("--ecsw-sweep", dest="ecsw_sweep", type=float, nargs="*", default=[0.1, 0.03, 0.01, 0.003],
                    help="ECSW tolerances of the error-vs-sampled-elements study (first sampling unit; none: skip)")
    ap.add_argument("--sweep-tests", dest="sweep_tests", type=int, default=2,
                    help="test samples of the sweep (at most --tests: it reuses their FOM runs)")
    ap.add_argument("--modes", type=int, nargs="*", default=[5, 10, 20, 40],
                    help="u modes of the error-vs-modes study (none: skip it)")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    log = logging.getLogger("rom_galerkin")

    snap = regression.load_snapshots(args.fields, args.case, args.protocol)
    names = list(snap.box.names)

    def fom_run(p, g):
        # the ROM's own protocol (built from its spec for this D), so both march the same load history
        from oomech.datasets.spec import ProtocolSpec
        prot = ProtocolSpec(rom.protocol["kind"], tuple((k, v) for k, v in rom.protocol["options"])).build(g.D)
        return simulate(rom.case, prot, p, mesh=rom.level, geometry=g, solver=fom_solver)

    def split(x):
        p = dict(zip(names, map(float, x)))
        return p, mesh_mod.Geometry(D=p.pop("D"), t_zp=p.pop("t_zp"))

    t0 = time.perf_counter()
    rom = galerkin.reduce(snap, energy=1.0 - args.energy, max_modes=tuple(args.max_modes))
    t_basis = time.perf_counter() - t0
    fom_solver = rom.meta["fom_solver"]        # the snapshots' time integration, for FOM and ROM alike
    tr = snap.where("train")
    pl, gl = zip(*[split(x) for x in tr.X[: args.ecsw_samples]])
    hypers, t_ecsw, trainings = {}, {}, {}
    for unit in args.sampling:
        t0 = time.perf_counter()
        trainings[unit] = galerkin.ecsw_training(rom, list(pl), list(gl), every=2, unit=unit)
        hypers[f"ecsw_{unit}"] = galerkin.sampled(rom, trainings[unit], args.ecsw_tol)
        t_ecsw[unit] = time.perf_counter() - t0
        log.info("basis %.1f s, ECSW (%ss) %.1f s: %s", t_basis, unit, t_ecsw[unit], hypers[f"ecsw_{unit}"].meta["ecsw"])
    models = {"galerkin": rom} | hypers
    te = snap.where("test")
    rows, foms = [], {}
    for i, x in enumerate(te.X[: args.tests]):
        p, g = split(x)
        r = {"sample": i}
        t0 = time.perf_counter()
        fom = fom_run(p, g)
        r["fom_seconds"] = time.perf_counter() - t0
        r["fom_steps"] = int(fom.sizes["step_time"])
        foms[tuple(x)] = fom
        for name, m in models.items():
            t0 = time.perf_counter()
            ds = galerkin.simulate(m, params=p, geometry=g)
            r[f"{name}_seconds"] = time.perf_counter() - t0
            r[f"{name}_status"] = ds.attrs["status"]
            r[f"{name}_newton_iterations_per_step"] = float(ds.attrs["newton_iterations_per_step"])
            r[f"{name}_steps"] = int(ds.sizes["step_time"])     # with the wall time: where a slow run's time went
            r |= {f"{name}_{k}": v for k, v in errors(ds, fom).items()}
        rows.append(r)
        log.info("test %d: %s", i, {k: round(v, 5) if isinstance(v, float) else v for k, v in r.items()})
    # error and speed vs the number of sampled elements: one training, several tolerances
    sweep = []
    unit = args.sampling[0]
    n_sweep = min(args.sweep_tests, len(rows))
    if args.ecsw_sweep and n_sweep < args.sweep_tests:
        log.warning("--sweep-tests %d > the %d test rows run: the sweep uses %d", args.sweep_tests, len(rows), n_sweep)
    for tol in args.ecsw_sweep:
        h = galerkin.sampled(rom, trainings[unit], tol)
        row = {"tol": tol, "unit": unit} | {k: h.meta["ecsw"][k] for k in ("residual", "zp_elements", "op_elements",
                                                                           "zp_sampled", "op_sampled", "of")}
        per = []
        for i, x in enumerate(te.X[:n_sweep]):
            if tol == args.ecsw_tol:     # the main comparison ran this model already
                r = rows[i]
                per.append({"status": r[f"ecsw_{unit}_status"],
                            "speedup": r["fom_seconds"] / r[f"ecsw_{unit}_seconds"]}
                           | {k: r[f"ecsw_{unit}_{k}"] for k in ("force_error_max", "volume_zp_error_pp")})
                continue
            p, g = split(x)
            t0 = time.perf_counter()
            ds = galerkin.simulate(h, params=p, geometry=g, max_wall=4 * rows[i]["fom_seconds"])
            secs = time.perf_counter() - t0
            per.append({"status": ds.attrs["status"], "speedup": rows[i]["fom_seconds"] / secs}
                       | errors(ds, foms[tuple(x)]))
        row |= {"status": [q["status"] for q in per],
                "force_error_max": max(q["force_error_max"] for q in per),
                "volume_zp_error_pp": max(q["volume_zp_error_pp"] for q in per),
                "speedup_mean": float(np.mean([q["speedup"] for q in per]))}
        sweep.append(row)
        log.info("ECSW sweep %s", row)
    modes = []
    ku_max = rom.blocks["u"][1] - rom.n_supremizers
    for k in args.modes:
        if k > ku_max:
            continue
        m = rom.truncated(k, max(k // 2, 1), rom.blocks["p"][1] - rom.blocks["p"][0])
        es, status = [], []
        for x in te.X[:2]:
            p, g = split(x)
            fom = foms.get(tuple(x)) or fom_run(p, g)
            # a poor basis may not converge, or crawl through contact onset: give up after 2 cuts
            # or 60 s and report what converged
            ds = galerkin.simulate(m, params=p, geometry=g, stepping=solver.Stepping(max_cuts=2), max_wall=60.0)
            status.append(ds.attrs["status"])
            es.append(errors(ds, fom))
        modes.append({"u_modes": k, "mu_modes": max(k // 2, 1), "total_modes": m.k, "status": status,
                      "force_error_max": max(e["force_error_max"] for e in es),
                      "volume_zp_error_pp": max(e["volume_zp_error_pp"] for e in es)})
        log.info("modes %s", modes[-1])

    def agg(key, name):
        return float(np.max([r[f"{name}_{key}"] for r in rows]))

    out = {"mesh": rom.level, "fields": args.fields, "case": rom.case,
           "protocol": rom.protocol["label"], "fom_solver": fom_solver,
           "n_train": int(tr.X.shape[0]),
           "modes": rom.blocks, "supremizers": rom.n_supremizers, "inf_sup": rom.meta["inf_sup"],
           "offline_seconds": {"basis_and_supremizers": t_basis} | {f"ecsw_training_{u}": t for u, t in t_ecsw.items()},
           "ecsw": {u: h.meta["ecsw"] for u, h in hypers.items()}, "tests": rows, "error_vs_modes": modes,
           "error_vs_sampled_elements": sweep,
           "summary": {name: {"force_error_max": agg("force_error_max", name),
                              "volume_zp_error_pp": agg("volume_zp_error_pp", name),
                              "speedup_mean": float(np.mean([r["fom_seconds"] / r[f"{name}_seconds"] for r in rows]))}
                       for name in models},
           "goal": {"speedup": 100.0, "force_error_max": 0.01, "volume_zp_error_pp": 0.3}}
    provenance.write(out, args.out)
    print({k: v for k, v in out["summary"].items()})


if __name__ == "__main__":
    main()
