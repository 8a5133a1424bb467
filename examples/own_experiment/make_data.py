"""Writes the CSV exports of a virtual lab whose protocols differ from the paper's.

Seven compressed oocytes, each with its own diameter, zona thickness and matrix stiffness
(scatter about the values in ``truth.toml``), on two protocols of this lab:

* ``ramp_hold.txt``: 2 um/s to delta = 0.5, then a 120 s hold;
* ``slow_cycle.txt``: 0.5 um/s to delta = 0.4 and back.

For each specimen and protocol the full-order model at its converged defaults (FOM
revision 3: the graded mesh and the default solver) gives the force and the ZP / OP
volumes; the lab's recorder adds what real exports have:
a trigger offset (the recorder starts 1-5 s before the loading, a pre-trigger per specimen that
the specimens table records as ``t0_s``), a force baseline offset,
sensor noise (0.3 uN), a sampling rate of its own per specimen (10, 20 or 25 Hz, time in
ms, force in mN, an extra temperature column), and ZP volumes read from images at
irregular times (noise 0.003). The truth is written to ``truth.toml`` beside the data;
no workflow reads it.

    python examples/own_experiment/make_data.py          # about 8 min (14 FOM runs in turn)
"""
from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PROTOCOLS = {"ramp_hold": [(0.0, 0.0), (None, 0.5), (120.0, 0.5)],     # (duration s or None: ramp at RATE, delta)
             "slow_cycle": [(0.0, 0.0), (None, 0.4), (None, 0.0)]}
RATES_UM_S = {"ramp_hold": 2.0, "slow_cycle": 0.5}
N_SPECIMENS = 7
NOMINAL_D_UM = 142.71


def protocol_file(name: str, D: float) -> str:
    """The (time s, delta) breakpoints of one of the lab's protocols at diameter D."""
    rows, t, d_prev = [], 0.0, 0.0
    for dur, d in PROTOCOLS[name]:
        if rows:
            t += abs(d - d_prev) * D / RATES_UM_S[name] if dur is None else dur
        rows.append(f"{t:.6g} {d:g}")
        d_prev = d
    return "\n".join(rows) + "\n"


def main(argv=None):
    from oomech.fom import mesh
    from oomech.fom.parameters import Parameters
    from oomech.fom.simulate import simulate

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(HERE))
    ap.add_argument("--seed", type=int, default=2026)
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    truth = tomllib.loads((HERE / "truth.toml").read_text())
    rng = np.random.default_rng(a.seed)
    # the lab's protocols as delta(t) files, timed at the nominal diameter; every specimen
    # follows the same delta(t) (its platen approach u = delta D scales with its own D)
    for name in PROTOCOLS:
        (out / f"{name}.txt").write_text(protocol_file(name, NOMINAL_D_UM))
    spec_rows = ["specimen,D_um,t_zp_um,t0_s,notes"]
    force = {name: ["specimen,time_ms,force_mN,temperature_C"] for name in PROTOCOLS}
    volumes = {name: ["specimen,time_s,volume_zp,volume_op"] for name in PROTOCOLS}
    base = truth["parameters"]
    sc = truth["scatter"]
    for k in range(N_SPECIMENS):
        label = f"E{k + 1}"
        D = float(rng.normal(NOMINAL_D_UM, sc["D_um_sd"]))
        t_zp = float(rng.normal(14.43, sc["t_zp_um_sd"]))
        c0 = float(base["c0"] * np.exp(rng.normal(0.0, sc["c0_log_sd"])))
        lead = float(rng.uniform(1.0, 5.0))                 # the recorder's pre-trigger, s
        spec_rows.append(f"{label},{D:.2f},{t_zp:.2f},{lead:.3f},virtual")
        params = Parameters(dict(base, c0=c0))
        for name in PROTOCOLS:
            ds = simulate("compression", str(out / f"{name}.txt"), params, geometry=mesh.Geometry(D, t_zp))
            if ds.attrs["status"] != "ok":
                raise RuntimeError(f"{label} {name}: {ds.attrs['reason']}")
            t_model, F_model = ds.step_time.values, ds.force_step.values
            rate = float(rng.choice([10.0, 20.0, 25.0]))
            t_rec = np.arange(0.0, lead + t_model[-1], 1.0 / rate)
            F = np.interp(t_rec - lead, t_model, F_model, left=0.0)
            F = F + float(rng.normal(0.0, 0.8)) + rng.normal(0.0, truth["noise"]["force_uN"], t_rec.size)
            temp = 21.0 + 0.3 * np.sin(t_rec / 60.0)
            force[name] += [f"{label},{1e3 * ti:.1f},{1e-3 * fi:.7f},{ci:.2f}" for ti, fi, ci in zip(t_rec, F, temp)]
            n_img = 6 if name == "ramp_hold" else 7
            t_img = np.sort(rng.uniform(0.0, t_model[-1], n_img))
            t_img[0] = 0.0
            vz = np.interp(t_img, ds.step_time.values, ds.volume_zp_step.values)
            vo = np.interp(t_img, ds.step_time.values, ds.volume_op_step.values)
            vz = vz + rng.normal(0.0, truth["noise"]["volume_zp"], n_img)
            volumes[name] += [f"{label},{lead + ti:.2f},{z:.5f},{o:.5f}" for ti, z, o in zip(t_img, vz, vo)]
            print(f"{label} {name}: D {D:.1f} um, t_zp {t_zp:.2f} um, c0 {c0:.4g} Pa, {t_rec.size} samples at "
                  f"{rate:g} Hz, trigger {lead:.2f} s before the loading", flush=True)
    (out / "specimens.csv").write_text("\n".join(spec_rows) + "\n")
    for name in PROTOCOLS:
        (out / f"force_{name}.csv").write_text("\n".join(force[name]) + "\n")
        (out / f"volumes_{name}.csv").write_text("\n".join(volumes[name]) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
