"""Writing a discrepancy run: findings (JSON + Markdown) and the gap before/after (PNG)."""
from __future__ import annotations

from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from oomech import io
from oomech.io import atomic_path, save_figure


def findings(res) -> dict:
    return {"answer": res.answer, "reason": res.reason, "baseline": res.baseline, "added": res.added,
            "scores": [{"name": s.name, "strength": s.strength, "ssr": s.ssr, "lopo": s.lopo, "ic": s.ic}
                       for s in [res.baseline_score] + list(res.scores)],
            "localisation": res.localisation, "gap": res.gap, "fom_runs": res.fom_runs, "seconds": res.seconds}


def markdown(f) -> str:
    out = ["# Discrepancy", "", f"**Answer: {f['answer']}** — {f['reason']}", "",
           "| model | strength | SSR | leave-one-protocol-out | IC |", "|---|---|---|---|---|"]
    for s in f["scores"]:
        out.append(f"| {s['name']} | {s['strength']:.3g} | {s['ssr']:.3e} | {s['lopo']:.3e} | {s['ic']:.1f} |")
    out += ["", "Where the baseline disagrees (RMS relative to the maximum; volumes in pp):", "",
            "| protocol | phase | quantity | RMS | bias | lag-1 |", "|---|---|---|---|---|---|"]
    for r in sorted(f["localisation"]["rows"], key=lambda r: -r["rms"]):
        out.append(f"| {r['protocol']} | {r['phase']} | {r['quantity']} | {r['rms']:.3g} | {r['bias']:.3g} | {r['lag1']:.2f} |")
    out += ["", "| protocol | quantity | gap before | gap after |", "|---|---|---|---|"]
    for g in f["gap"]:
        out.append(f"| {g['protocol']} | {g['quantity']} | {g['before']:.3g} | {g['after']:.3g} |")
    return "\n".join(out) + "\n"


def figure(f, path):
    matplotlib.use("Agg")

    labels = [f"{g['protocol']}\n{g['quantity']}" for g in f["gap"]]
    x = np.arange(len(labels))
    fig, ax = plt.subplots(figsize=(max(6, 1.3 * len(labels)), 3.6))
    ax.bar(x - 0.2, [g["before"] for g in f["gap"]], 0.4, label="baseline")
    ax.bar(x + 0.2, [g["after"] for g in f["gap"]], 0.4, label=f"with {f['answer']}" if f["added"] else "(nothing added)")
    ax.set_xticks(x, labels, fontsize=7)
    ax.set_ylabel("RMS gap (force: / max; volume: pp)")
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)


def write(res, out_dir) -> dict:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    f = findings(res)
    io.write_json(f, out / "discrepancy.json")
    with atomic_path(out / "discrepancy.md") as tmp:
        Path(tmp).write_text(markdown(f))
    figure(f, out / "gap.png")
    return f
