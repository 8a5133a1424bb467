"""Singular-value decay of the POD bases of a reduced model (a PNG)."""
from __future__ import annotations

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from oomech.io import save_figure


def decay(singular_values) -> tuple[np.ndarray, np.ndarray]:
    """(sigma_k / sigma_1, energy left out after k modes), k = 1 .. n: what truncation by
    energy reads (1 - sum_{j<=k} sigma_j^2 / sum_j sigma_j^2; zero for an all-zero input)."""
    s = np.asarray(singular_values, float)
    e = np.cumsum(s ** 2)
    total = e[-1] if e.size and e[-1] > 0 else 1.0
    first = s[0] if s.size and s[0] > 0 else 1.0
    return s / first, np.clip(1.0 - e / total, 0.0, None)


def singular_value_figure(bases: dict, path, title: str = "") -> dict:
    """Plot, per field, sigma_k / sigma_1 and the energy left out against the mode number
    (up to three times the most modes kept, at least 60), with the kept modes marked.
    ``bases``: field -> (singular values, modes kept). Returns the plotted curves,
    field -> (k, sigma_k / sigma_1, energy left out)."""
    matplotlib.use("Agg")

    curves = {}
    # the decay past a few times the kept modes is round-off: show up to there
    shown = max([60] + [3 * int(kept) for _, kept in bases.values()])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for i, (field, (s, kept)) in enumerate(bases.items()):
        rel, left = decay(s)
        k = np.arange(1, rel.size + 1)
        curves[field] = (k, rel, left)
        c = f"C{i}"
        # zeros cannot be drawn on a log axis: the floor of the plot stands for them
        a1.semilogy(k, np.maximum(rel, 1e-16), ".-", color=c, ms=3, lw=0.8, label=f"{field} ({kept} kept)")
        a2.semilogy(k, np.maximum(left, 1e-16), ".-", color=c, ms=3, lw=0.8, label=field)
        if 1 <= kept <= rel.size:
            a1.plot(kept, max(rel[kept - 1], 1e-16), "o", mfc="none", color=c, ms=8)
            a2.plot(kept, max(left[kept - 1], 1e-16), "o", mfc="none", color=c, ms=8)
    for a in (a1, a2):
        a.set_xlim(0, shown + 1)
    a1.set_xlabel("mode k")
    a1.set_ylabel("σ_k / σ_1")
    a1.legend(fontsize=8)
    a2.set_xlabel("modes kept k")
    a2.set_ylabel("snapshot energy left out")
    a2.legend(fontsize=8)
    fig.suptitle(title or "POD singular-value decay (circles: modes kept)")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return curves
