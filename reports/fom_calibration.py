"""Files of a FOM-in-the-loop calibration (calibration.fom_fit): parameters.toml,
calibration.json (estimates, 95 % intervals, identifiability, fit quality, the route and
why) and fit.png (data and the FOM at the estimate, residuals below)."""
from __future__ import annotations

from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from oomech import io


def parameters_toml(res) -> str:
    basis = res.estimates[0].interval_basis if res.estimates else ""
    lines = [f"# calibrated with the FOM in the loop (oomech calibrate --model fom); 95 % intervals from the {basis}"]
    for e in res.estimates:
        lines.append(f"{e.name} = {e.value:.6g}    # [{e.interval[0]:.4g}, {e.interval[1]:.4g}], {e.status}")
    return "\n".join(lines) + "\n"


def summary(res, why: str) -> dict:
    return {"route": res.route, "why": why, "fom_runs": res.fom_runs, "seconds": res.seconds,
            "objective": res.fit.objective, "quality": res.quality,
            "estimates": [{"name": e.name, "value": e.value, "sd_log": e.sd_log, "interval_95": list(e.interval),
                           "status": e.status, "log_scale": e.log_scale, "bounds": list(e.bounds),
                           "sd_log_noise": e.sd_log_noise, "sd_log_specimens": e.sd_log_specimens,
                           "interval_basis": e.interval_basis}
                          for e in res.estimates],
            "held": dict(res.space.held)}


def figure(res):
    matplotlib.use("Agg")

    n = len(res.targets)
    fig, ax = plt.subplots(2, 2 * n, figsize=(6.5 * n, 5.2), squeeze=False,
                           gridspec_kw={"height_ratios": [3, 1]}, sharex="col")
    for j, (t, p) in enumerate(zip(res.targets, res.predictions)):
        name = Path(t.protocol).stem
        for k, (q, label, unit) in enumerate((("force", "force", "µN"), ("volume_zp", "ZP volume", "V/V0"))):
            a, r = ax[0, 2 * j + k], ax[1, 2 * j + k]
            tt = t.time if q == "force" else t.image_time
            d = t.force if q == "force" else t.volume_zp
            if tt.size == 0:
                a.set_visible(False)
                r.set_visible(False)
                continue
            m = np.asarray(p[q])
            a.plot(tt, d, ".", ms=3 if q == "force" else 6, color="0.4", label="data")
            curve = res.curves[j] if res.curves else None
            if q != "force" and t.pixel_um is not None:
                curve = None                         # the data's volumes are imaged; so are the model's, at its times
            if curve is not None:                    # the FOM's own steps, not only the data's times
                a.plot(curve["time"], curve[q], "-", color="C0", label="FOM at the estimate")
            else:
                a.plot(tt, m, "-", color="C0", label="FOM at the estimate")
            a.set_title(f"{name} ({t.case}): {label}", fontsize=10)
            a.set_ylabel(f"{label} ({unit})")
            r.plot(tt, d - m, ".", ms=3 if q == "force" else 6, color="C3")
            r.axhline(0, color="0.5", lw=0.8)
            r.set_ylabel(f"data - FOM ({unit})")
            r.set_xlabel("time (s)")
            if j == 0 and k == 0:
                a.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


def write(res, out_dir, why: str) -> dict:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    io.write_text(parameters_toml(res), out / "parameters.toml")
    s = summary(res, why)
    io.write_json(s, out / "calibration.json")
    fig = figure(res)
    io.save_figure(fig, out / "fit.png", dpi=110)
    return s
