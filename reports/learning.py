"""Learning curves of a surrogate's training (netCDF data and a PNG)."""
from __future__ import annotations

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import xarray as xr

from oomech.io import save_figure


def learning_dataset(result):
    e = np.arange(1, result.train_loss.shape[0] + 1)
    return xr.Dataset({"train_loss": (("epoch", "member"), result.train_loss, {"units": "1", "long_name": "training MSE of scaled POD coefficients"}),
                       "validation_loss": (("epoch", "member"), result.val_loss, {"units": "1", "long_name": "validation MSE of scaled POD coefficients"}),
                       "best_epoch": ("member", result.best_epoch + 1, {"units": "1", "long_name": "epoch kept (early stopping)"})},
                      coords={"epoch": ("epoch", e, {"units": "1", "long_name": "epoch"}),
                              "member": ("member", np.arange(result.train_loss.shape[1]), {"units": "1", "long_name": "ensemble member"})})


def learning_figure(ds, path):
    matplotlib.use("Agg")

    fig, ax = plt.subplots(figsize=(6, 4))
    for m in ds.member.values:
        ax.semilogy(ds.epoch, ds.train_loss.sel(member=m), color="C0", alpha=0.5, lw=0.8, label="train" if m == 0 else None)
        ax.semilogy(ds.epoch, ds.validation_loss.sel(member=m), color="C1", alpha=0.7, lw=0.8, label="validation" if m == 0 else None)
        b = int(ds.best_epoch.sel(member=m))
        ax.plot(b, float(ds.validation_loss.sel(member=m, epoch=b)), "k.", ms=4)
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE (scaled POD coefficients)")
    ax.legend()
    ax.set_title("surrogate ensemble: learning curves (dots: kept)")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
