"""Plots of FE fields: J in the reference and deformed configurations (Figs. 2c/3c)."""
from __future__ import annotations

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import xarray as xr
from matplotlib.tri import Triangulation


def j_figure(points, triangles, u, J, title=""):
    """points (n, 2) reference vertices, triangles (ne, 3), u (n, 2), J (ne,) element values."""
    matplotlib.use("Agg")

    fig, axes = plt.subplots(1, 2, figsize=(9, 4.5), sharey=True)
    vmin, vmax = float(np.min(J)), float(np.max(J))
    for ax, pts, label in ((axes[0], points, "reference"), (axes[1], points + u, "deformed")):
        tri = Triangulation(pts[:, 0], pts[:, 1], triangles)
        pc = ax.tripcolor(tri, facecolors=J, vmin=vmin, vmax=vmax, cmap="viridis", edgecolors="none")
        ax.set_aspect("equal")
        ax.set_xlabel("r [um]")
        ax.set_title(label)
    axes[0].set_ylabel("z [um]")
    fig.colorbar(pc, ax=axes, label="J = dv/dV", shrink=0.85)
    if title:
        fig.suptitle(title)
    return fig


def derived_dataset(scan, outline_ref, outline_def, time_s: float):
    """The derived fields of one snapshot as a Dataset: the fibre inclination along the
    equatorial scan line (reference and deformed, :class:`oomech.fom.postprocess.ScanLine`)
    and the nucleus sector outline (reference and deformed)."""
    return xr.Dataset(
        {"theta_ref": ("scan_point", scan.theta_ref, {"units": "deg", "long_name": "reference fibre inclination"}),
         "theta_def": ("scan_point", scan.theta_def, {"units": "deg", "long_name": "deformed mean fibre angle to e_R"}),
         "nucleus_ref": (("coord", "outline_point"), outline_ref, {"units": "um", "long_name": "nucleus sector outline, reference"}),
         "nucleus_def": (("coord", "outline_point"), outline_def, {"units": "um", "long_name": "nucleus sector outline, deformed"})},
        coords={"t_hat": ("scan_point", scan.t_hat, {"units": "1", "long_name": "normalised ZP thickness coordinate"}),
                "coord": ("coord", np.array(["r", "z"]), {"units": "1", "long_name": "component"})},
        attrs={"time_s": float(time_s), "scan_line": "equator, perpendicular to the load"})
