"""Data model and figure of the strip benchmark (Sec. 5.4, like Fig. 12b/c)."""
from __future__ import annotations

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import xarray as xr


def strip_dataset(res, params, version: str):
    ds = xr.Dataset(
        {
            "J": ("t_hat", res.J, {"units": "1", "long_name": f"volume ratio J at stretch {res.stretch}"}),
            "theta": ("t_hat", res.theta_deg, {"units": "degree", "long_name": "fibre inclination theta(t^) (Eq. 6)"}),
            "t_hat_current": ("t_hat", res.t_hat_current, {"units": "1", "long_name": "normalised current thickness"}),
            "volume": ("stretch", res.volume, {"units": "1", "long_name": "strip relative volume V/V0, graded theta"}),
            "J_theta": ("theta_scan", res.J_theta, {"units": "1", "long_name": "material-point J vs uniform theta"}),
        },
        coords={
            "t_hat": ("t_hat", res.t_hat, {"units": "1", "long_name": "normalised reference thickness"}),
            "stretch": ("stretch", res.stretches, {"units": "1", "long_name": "equibiaxial in-plane stretch"}),
            "theta_scan": ("theta_scan", res.theta_grid_deg, {"units": "degree", "long_name": "uniform inclination"}),
        },
    )
    for name, v in res.volume_uniform.items():
        ds[f"volume_{name}"] = ("stretch", v, {"units": "1", "long_name": f"strip V/V0 with uniform {name}"})
    ds.attrs.update({
        "title": "oomech strip benchmark: drained long-term equibiaxial extension (c_fd = 0)",
        "theta_min_deg": res.theta_min_deg, "J_min": res.J_min, "J_int": res.J_int, "J_ext": res.J_ext,
        "valley_J": res.valley_J, "applied_stretch": res.stretch, "oomech_version": version,
        **{f"param_{k}": (float(v) if not isinstance(v, int) else v) for k, v in params.items()},
    })
    return ds


def strip_summary(res) -> dict:
    return {
        "stretch": res.stretch,
        "theta_min_deg": res.theta_min_deg,
        "theta_min_paper_fe_deg": 62.29,
        "J_min": res.J_min,
        "J_theta_int": res.J_int,
        "J_theta_ext": res.J_ext,
        "valley_J": res.valley_J,
        "volume_at_stretch": float(np.interp(res.stretch, res.stretches, res.volume)),
        "volume_increasing": bool(np.all(np.diff(res.volume) > 0)),
    }


def strip_figure(res):
    matplotlib.use("Agg")

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    ax1.plot(res.stretches, res.volume, "k--", label=r"graded $\theta(\hat t)$")
    styles = {"theta_int": ("tab:blue", r"$\theta^{int}$"), "theta_min": ("tab:purple", r"$\theta^{min}$"),
              "theta_ext": ("tab:red", r"$\theta^{ext}$")}
    for name, v in res.volume_uniform.items():
        ax1.plot(res.stretches, v, color=styles[name][0], label=styles[name][1])
    ax1.set_xlabel(r"stretch $\lambda$")
    ax1.set_ylabel(r"strip relative volume $V/V_0$")
    ax1.legend()
    ax1.set_title("(b) relative volume vs stretch")
    ax2.plot(res.J, res.t_hat_current, "k--", label=r"graded $\theta(\hat t)$")
    ax2.axvline(1.0, color="0.7", lw=0.8)
    ax2.set_xlabel(f"J at $\\lambda$ = {res.stretch:g}")
    ax2.set_ylabel(r"normalised current thickness $\hat t'$")
    ax2.set_title(rf"(c) J profile; $\theta^{{min}}$ = {res.theta_min_deg:.2f}°")
    ax2.legend()
    fig.tight_layout()
    return fig
