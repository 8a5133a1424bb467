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


def protocol_label(tag: str) -> str:
    """``compression_ramp_hold`` -> ``compression\nramp_hold`` (case over protocol name)."""
    case, _, name = str(tag).partition("_")
    return f"{case}\n{name}" if name else case


def figure(f, path):
    """The systematic gap before and after the named addition, per protocol: the force
    (RMS relative to its maximum, %) and the ZP volume (pp) on separate panels."""
    matplotlib.use("Agg")

    panels = [(q, [g for g in f["gap"] if g["quantity"] == q]) for q in ("force", "volume_zp")]
    panels = [(q, gs) for q, gs in panels if gs]
    fig, axes = plt.subplots(1, len(panels), figsize=(max(6, 2.0 * sum(len(gs) for _, gs in panels) + 2), 3.8),
                             squeeze=False)
    after = f"with {f['answer']}" if f["added"] else "(nothing added)"
    for ax, (q, gs) in zip(axes[0], panels):
        x = np.arange(len(gs))
        scale = 100.0 if q == "force" else 1.0
        ax.bar(x - 0.2, [scale * g["before"] for g in gs], 0.4, label="baseline")
        ax.bar(x + 0.2, [scale * g["after"] for g in gs], 0.4, label=after)
        ax.set_xticks(x, [protocol_label(g["protocol"]) for g in gs], fontsize=8)
        ax.set_ylabel("RMS gap (% of the peak force)" if q == "force" else "RMS gap (pp of V/V0)")
        ax.set_title("force" if q == "force" else "ZP volume", fontsize=10)
        ax.legend(fontsize=8)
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
