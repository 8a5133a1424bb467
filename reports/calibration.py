"""Writing a calibration: parameters with uncertainties (TOML + netCDF), fit curves
(netCDF + PNG) and the verification table (Markdown + JSON)."""
from __future__ import annotations

import json
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import xarray as xr

from oomech import io
from oomech.calibration import uncertainty
from oomech.fom.parameters import SPECS
from oomech.io import atomic_path, save_figure


def parameters_toml(result) -> str:
    lines = ["# oomech calibration: calibrated parameters (SI; D, t_zp in um).",
             "# Values are FOM-verified where [verification] says so; sd_log is the sd of ln(value)",
             "# (data part from the Laplace approximation, surrogate part from the ensemble members,",
             "# numerical part from the FOM's time-discretisation error, mesh part from its",
             "# mesh-discretisation error where it was estimated).", ""]
    vals = result.values
    lines.append("[parameters]")
    for e in result.estimates:
        lines.append(f"{e.name} = {vals[e.name]!r}")
    for n, v in result.space.held.items():
        lines.append(f"{n} = {float(v)!r}   # held")
    lines.append("")
    for e in result.estimates:
        lines += [f"[uncertainty.{e.name}]", f"status = \"{e.status}\"", f"sd_log = {e.sd_log!r}",
                  f"sd_log_data = {e.sd_log_data!r}", f"sd_log_surrogate = {e.sd_log_surrogate!r}",
                  f"sd_log_numerical = {e.sd_log_numerical!r}", f"sd_log_mesh = {e.sd_log_mesh!r}",
                  f"interval95 = [{e.interval[0]!r}, {e.interval[1]!r}]",
                  f"profile_interval95 = [{e.profile_interval[0]!r}, {e.profile_interval[1]!r}]",
                  f"box = [{e.box[0]!r}, {e.box[1]!r}]", ""]
    for p in uncertainty.correlated_pairs(result.laplace.correlation, list(result.space.free)):
        lines.append(f"# correlated: {p['a']}-{p['b']} r = {p['r']:+.3f} (a combination is determined; "
                     "read the profile interval)")
    v = result.verification
    lines += ["[verification]", f"model = \"{'fom' if v is not None else 'none'}\""]
    if v is not None:
        lines.append(f"refined = {str(v.refined).lower()}")
        lines.append(f"fom_runs_refinement = {len(v.iterations) - 1}")
        lines.append(f"fom_chi2_steps = {sum(1 for st in v.polish if st['accepted'])}")
    return "\n".join(lines) + "\n"


def verification_table(result) -> dict:
    rows = []
    for t in result.targets:
        row = {"protocol": t.tag}
        for k, val in result.quality_surrogate.get(t.tag, {}).items():
            row[f"surrogate.{k}"] = val
        if result.verification is not None:
            for k, val in result.verification.quality_fom.get(t.tag, {}).items():
                row[f"fom.{k}"] = val
            for k, val in result.verification.gap.get(t.tag, {}).items():
                row[f"gap.{k}"] = val
        rows.append(row)
    return {"rows": rows, "objective_surrogate": result.fit.objective,
            "objective_fom": None if result.verification is None else result.verification.objective_fom,
            "refined": None if result.verification is None else result.verification.refined,
            "refinement": [] if result.verification is None else list(result.verification.iterations),
            "polish": [] if result.verification is None else list(result.verification.polish),
            "seconds": result.seconds, "evaluations": result.fit.n_evals, "method": result.fit.method,
            "estimates": [{"name": e.name, "value": result.values[e.name], "sd_log": e.sd_log, "status": e.status,
                           "sd_log_data": e.sd_log_data, "sd_log_surrogate": e.sd_log_surrogate,
                           "sd_log_numerical": e.sd_log_numerical, "sd_log_mesh": e.sd_log_mesh,
                           "interval95": list(e.interval), "profile_interval95": list(e.profile_interval)}
                          for e in result.estimates],
            "correlation": np.nan_to_num(result.laplace.correlation).tolist(), "free": list(result.space.free),
            "correlated_pairs": uncertainty.correlated_pairs(result.laplace.correlation, list(result.space.free)),
            "residual_lag1": list(result.laplace.rho), "n_eff": result.laplace.n_eff,
            "time_discretisation_force_error_rms": {} if result.numerical is None else result.numerical.force_error_rms,
            "mesh_discretisation": {} if result.mesh is None else
            {"mesh": result.mesh.mesh, "finer": result.mesh.finer, "force_error_rms": result.mesh.force_error_rms}}


def markdown(table) -> str:
    out = ["# Calibration", "", f"Search: {table['method']}, {table['evaluations']} surrogate evaluations, "
           f"{table['seconds']['search']:.1f} s; uncertainty {table['seconds']['uncertainty']:.1f} s; "
           f"verification {table['seconds']['verification']:.1f} s.", "",
           "| parameter | value | sd(ln) | of which data / surrogate / numerical (time, mesh) | 95 % interval | status |",
           "|---|---|---|---|---|---|"]
    for e in table["estimates"]:
        iv = e["interval95"] if e["status"] == "identifiable" else e["profile_interval95"]
        val = f"{e['value']:.4g}" if e["status"] == "identifiable" else "(not determined)"
        parts = " / ".join(f"{e.get(k, float('nan')):.3g}" for k in ("sd_log_data", "sd_log_surrogate", "sd_log_numerical"))
        parts += f", {e.get('sd_log_mesh', 0.0):.3g}"
        out.append(f"| {e['name']} | {val} | {e['sd_log']:.3g} | {parts} | [{iv[0]:.4g}, {iv[1]:.4g}] | {e['status']} |")
    out += _pairs_lines(table.get("correlated_pairs", []))
    out += ["", "| protocol | quantity | value |", "|---|---|---|"]
    for r in table["rows"]:
        for k, v in r.items():
            if k != "protocol":
                out.append(f"| {r['protocol']} | {k} | {v:.4g} |")
    if table["refined"]:
        out += ["", f"The surrogate-vs-FOM gap exceeded the tolerance: refined with {len(table['refinement']) - 1} "
                    "FOM-in-the-loop iteration(s) (output space mapping)."]
    td = table.get("time_discretisation_force_error_rms") or {}
    if td:
        out += ["", "Time-discretisation error of the FOM at the estimate (Richardson, one bisection of every "
                    "step), force RMS relative to the residual RMS: "
                    + ", ".join(f"{k} {v:.2f}" for k, v in td.items())
                    + "; its effect on the estimate is the numerical part of sd(ln)."]
    md = table.get("mesh_discretisation") or {}
    if md:
        out += ["", f"Mesh-discretisation error of the FOM at the estimate ({md['mesh']} mesh against {md['finer']}, "
                    "on the same steps), force RMS relative to the residual RMS: "
                    + ", ".join(f"{k} {v:.2f}" for k, v in md["force_error_rms"].items())
                    + "; its effect on the estimate is the mesh part of sd(ln)."]
    steps = [st for st in table.get("polish", []) if st["accepted"]]
    if steps:
        out += ["", f"Steps on the FOM ({steps[0].get('model', '')}): {len(steps)}, chi^2 {steps[0]['chi2_before']:.6g} -> "
                    f"{steps[-1]['chi2_after']:.6g} (weights re-estimated per step); the intervals are the "
                    "Laplace approximation with the FOM's Jacobian."]
    return "\n".join(out) + "\n"


def pairs_sentence(pairs) -> str:
    """The report's sentence on the strongly correlated pairs ("" when there are none);
    the Markdown and HTML reports both use it."""
    if not pairs:
        return ""
    return ("Strongly correlated pairs (Laplace, |r| >= 0.95): "
            + ", ".join(f"{p['a']}-{p['b']} {p['r']:+.2f}" for p in pairs)
            + ". The data determine a combination of each pair better than either; along that ridge "
              "the linear interval can be too short, read the profile interval.")


def _pairs_lines(pairs) -> list:
    return ["", pairs_sentence(pairs)] if pairs else []


def curves_dataset(result):
    data, coords = {}, {}
    for j, t in enumerate(result.targets):
        tg = t.tag
        coords[f"time_{tg}"] = (f"time_{tg}", t.time, {"units": "s", "long_name": f"force sample times, {tg}"})
        coords[f"image_time_{tg}"] = (f"image_{tg}", t.image_time, {"units": "s", "long_name": f"image times, {tg}"})
        data[f"force_data_{tg}"] = (f"time_{tg}", t.force, {"units": "uN", "long_name": "measured mean force"})
        data[f"volume_zp_data_{tg}"] = (f"image_{tg}", t.volume_zp, {"units": "1", "long_name": "measured mean ZP V/V0"})
        preds = [("surrogate", result.surrogate_pred[j])]
        if result.verification is not None:
            preds.append(("fom", result.verification.fom_pred[j]))
        for name, p in preds:
            data[f"force_{name}_{tg}"] = (f"time_{tg}", np.asarray(p["force"]), {"units": "uN", "long_name": f"{name} force at the optimum"})
            data[f"volume_zp_{name}_{tg}"] = (f"image_{tg}", np.asarray(p["volume_zp"]), {"units": "1", "long_name": f"{name} ZP V/V0 at the optimum"})
    for e in result.estimates:
        data[f"param_{e.name}"] = ((), result.values[e.name], {"units": _unit(e.name), "long_name": f"calibrated {e.name} ({e.status})",
                                                               "sd_log": e.sd_log})
    return xr.Dataset(data, coords=coords, attrs={"kind": "calibration", "free": json.dumps(list(result.space.free))})


def _unit(name):
    return SPECS[name].unit if name in SPECS else "um"


def figure(result, path):
    """Per target: the force and the ZP volume (data, surrogate, FOM at the optimum), each
    with a panel of residuals (data - model) under it."""
    matplotlib.use("Agg")

    n = len(result.targets)
    fig, axes = plt.subplots(2 * n, 2, figsize=(10, 4.6 * n), squeeze=False, sharex="col",
                             gridspec_kw={"height_ratios": [3, 1] * n})
    for j, t in enumerate(result.targets):
        a, b = axes[2 * j]
        ra, rb = axes[2 * j + 1]
        a.plot(t.time, t.force, color="0.6", lw=0.8, label="data (mean)")
        b.plot(t.image_time, t.volume_zp, "ko", label="data (mean)")
        preds = [("surrogate", result.surrogate_pred[j], "C0--")]
        if result.verification is not None:
            preds.append(("FOM", result.verification.fom_pred[j], "C3-"))
        for name, p, style in preds:
            a.plot(t.time, p["force"], style, lw=1.2, label=name)
            b.plot(t.image_time, p["volume_zp"], style, marker=".", label=name)
            ra.plot(t.time, t.force - np.asarray(p["force"]), style[:2], lw=0.7, label=name)
            rb.plot(t.image_time, 100 * (t.volume_zp - np.asarray(p["volume_zp"])), style[:2], marker=".",
                    label=name)
        a.set(ylabel="force (µN)", title=f"{t.tag}: force")
        b.set(ylabel="ZP V/V0", title=f"{t.tag}: ZP volume")
        for r in (ra, rb):
            r.axhline(0.0, color="0.5", lw=0.8)
            r.set_xlabel("time (s)")
        ra.set_ylabel("data - model (µN)")
        rb.set_ylabel("data - model (pp)")
        a.legend(fontsize=8)
        b.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def write(result, out_dir) -> dict:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / "parameters.toml") as tmp:
        Path(tmp).write_text(parameters_toml(result))
    io.write_netcdf(curves_dataset(result), out / "calibration.nc")
    table = verification_table(result)
    io.write_json(table, out / "verification.json")
    with atomic_path(out / "verification.md") as tmp:
        Path(tmp).write_text(markdown(table))
    figure(result, out / "fit.png")
    return table


def screening_figure(ds, path, sobol=None):
    """Per observable: Morris mu* and sigma (normalised by the largest mu*) of ``ds``, or its
    Sobol S1 and ST; with ``sobol`` (a Sobol screening of the same observables) a second
    row of S1 / ST bars under the Morris one. Error bars: the confidence half-widths."""
    matplotlib.use("Agg")

    rows = [ds] + ([sobol] if sobol is not None else [])
    obs, par = list(ds.observable.values), list(ds.parameter.values)
    fig, axes = plt.subplots(len(rows), len(obs), figsize=(3.2 * len(obs), 3.0 * len(rows) + 0.4), squeeze=False)
    y = np.arange(len(par))
    for r, d in enumerate(rows):
        morris = "mu_star" in d
        for ax, o in zip(axes[r], obs):
            if morris:
                v, c, sd = (d[k].sel(observable=o).values for k in ("mu_star", "mu_star_conf", "sigma"))
                scale = v.max() if v.max() > 0 else 1.0
                ax.barh(y + 0.2, v / scale, 0.4, xerr=c / scale, color="C0", label="μ*")
                ax.barh(y - 0.2, sd / scale, 0.4, color="C1", label="σ")
                ax.set_xlabel("Morris μ*, σ (/ max μ*)", fontsize=8)
            else:
                for k, dy, col in (("S1", 0.2, "C2"), ("ST", -0.2, "C3")):
                    ax.barh(y + dy, d[k].sel(observable=o).values, 0.4, xerr=d[f"{k}_conf"].sel(observable=o).values,
                            color=col, label=k)
                ax.set_xlabel("Sobol index", fontsize=8)
            ax.set_yticks(y, par, fontsize=8)
            units = str(d.observable_units.sel(observable=o).values) if "observable_units" in d.coords else ""
            ax.set_title(f"{o} ({units})" if units and units != "1" else str(o), fontsize=9)
            if o == obs[0]:
                ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)
