"""Writing a discrepancy run: findings (JSON + Markdown) and the gap before/after (PNG)."""
from __future__ import annotations

from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from oomech import io
from oomech.io import atomic_path, save_figure
from oomech.reports.tables import markdown_table


def findings(res) -> dict:
    return {"answer": res.answer, "reason": res.reason, "baseline": res.baseline, "added": res.added,
            "scores": [{"name": s.name, "strength": s.strength,
                        "shape": None if s.shape is None else float(np.exp(s.shape)), "ssr": s.ssr, "lopo": s.lopo, "ic": s.ic, "lr": s.lr, "p": s.p, "explained": s.explained,
                        "lopo_gain": s.lopo_gain, "extra_parameters": s.n_extra}
                       for s in [res.baseline_score] + list(res.scores)],
            "evidence": res.evidence, "alternatives": res.alternatives, "proposal": res.proposal,
            "localisation": res.localisation, "gap": res.gap, "fom_runs": res.fom_runs, "seconds": res.seconds,
            "detection": list(res.detection)}


def _g(x) -> str:
    return "-" if x is None else f"{x:.3g}"


def _pct(x) -> str:
    return "-" if x is None or not np.isfinite(x) else f"{100 * x:.0f} %"


def evidence_rows(f) -> list:
    """One row per model (baseline first): fitted strength and shape, the likelihood ratio
    against the baseline and its p-value, the IC gain, the shares of the misfit explained
    and of the leave-one-protocol-out error removed, and the two verdicts."""
    flags = {c["name"]: c for c in (f.get("evidence") or {}).get("candidates", [])}
    yes = {True: "yes", False: "no"}
    base_ic = f["scores"][0]["ic"]
    return [{"model": s["name"], "strength": f"{s['strength']:.3g}", "shape": _g(s.get("shape")),
             "LR": f"{s.get('lr', 0.0):.1f}", "p": f"{s.get('p', 1.0):.2g}", "dIC": f"{base_ic - s['ic']:+.1f}",
             "explained": _pct(s.get("explained")), "leave-one-protocol-out gain": _pct(s.get("lopo_gain")),
             "significant": yes.get(flags.get(s["name"], {}).get("significant"), "-"),
             "admissible": yes.get(flags.get(s["name"], {}).get("admissible"), "-")} for s in f["scores"]]


def evidence_sentence(f) -> str:
    ev = f.get("evidence") or {}
    if not ev:
        return ""
    n = len(ev.get("candidates", []))
    return (f"Likelihood ratio against the baseline on {ev.get('n_eff', float('nan')):.0f} effective of "
            f"{ev.get('n', 0)} residuals (AR(1), from the best-fitting model's residuals), its chi-squared tail "
            f"tested at {ev['alpha']:g} / {n} candidates = {ev['level_per_candidate']:.2g}. Admissible: inside its "
            "range, removes at least 75 % of the baseline's misfit beyond the noise and 30 % of its "
            "leave-one-protocol-out excess (or leaves none). Two admissible candidates within 6 of each other in "
            "IC are ambiguous.")


def proposal_sentence(f) -> str:
    prop = f.get("proposal")
    if not prop or not prop.get("best"):
        return ""
    b = prop["best"]
    return (f"Experiment that would separate {prop['models'][0]} from {prop['models'][1]}: {b['case']}, "
            f"{b['protocol']}. The two fits differ there by up to {b['max_force_difference_uN']:.3g} uN and "
            f"{b['max_volume_difference_pp']:.2g} pp of ZP volume, a separation of {b['separation']:.1f} noise "
            f"standard deviations (force noise {prop['noise_uN']:.2g} uN, volume {100 * prop['volume_sd']:.1f} pp).")


def proposal_rows(f) -> list:
    prop = f.get("proposal") or {}
    return [{"case": r["case"], "protocol": r["protocol"], "separation (noise sd)": f"{r['separation']:.1f}",
             "max force difference (uN)": f"{r['max_force_difference_uN']:.3g}",
             "max ZP volume difference (pp)": f"{r['max_volume_difference_pp']:.2g}"} for r in prop.get("table", [])]


def detection_rows(f) -> list:
    """What the data can detect: one row per candidate and shape node."""
    return [{"candidate": d["name"],
             "shape": "-" if d.get("shape") is None else f"{d['shape_parameter']} = {d['shape']:.3g}",
             "smallest strength flagged in 9 of 10 noise draws (x reference)":
                 "not detectable" if d["strength"] is None else f"{d['strength']:.2g}"} for d in f.get("detection") or []]


def gap_rows(f) -> list:
    return [{"protocol": g["protocol"], "quantity": g["quantity"], "gap before": f"{g['before']:.3g}",
             "gap after": f"{g['after']:.3g}"} for g in f["gap"]]


def markdown(f) -> str:
    out = ["# Discrepancy", "", f"**Answer: {f['answer']}** — {f['reason']}", ""]
    if f.get("evidence"):
        out += [evidence_sentence(f), ""]
    out += markdown_table(evidence_rows(f))
    ev = f.get("evidence") or {}
    if ev.get("whiteness"):
        out += ["", f"Baseline residuals, lag-1 whiteness test at {ev['whiteness_level']:.2g}: " + ", ".join(
            f"block {w['block']} lag-1 {w['lag1']:.2f} (p {w['p']:.2g})" for w in ev["whiteness"])]
    for a in f.get("alternatives") or []:
        shape = f", {a['shape_parameter']} = {a['shape']:.3g}" if a.get("shape") is not None else ""
        out += ["", f"Fit with {a['name']}: strength {a['strength']:.3g}{shape}."]
    if proposal_sentence(f):
        out += ["", f"**{proposal_sentence(f)}**", "", *markdown_table(proposal_rows(f))]
    if detection_rows(f):
        ev = f.get("evidence") or {}
        out += ["", "What these data can detect: the smallest strength of each candidate (a multiple of its "
                "reference; a log-scaled one in either direction) at which the likelihood-ratio test at "
                f"{ev.get('level_per_candidate', float('nan')):.2g} would flag it in 9 of 10 noise draws, "
                "linearised at the baseline, with the best fit's residuals as the noise. It is a necessary "
                "condition of naming an effect, not a sufficient one.", "", *markdown_table(detection_rows(f))]
    rows = [{"protocol": r["protocol"], "phase": r["phase"], "quantity": r["quantity"], "RMS": f"{r['rms']:.3g}",
             "bias": f"{r['bias']:.3g}", "lag-1": f"{r['lag1']:.2f}"}
            for r in sorted(f["localisation"]["rows"], key=lambda r: -r["rms"])]
    out += ["", "Where the baseline disagrees (RMS relative to the maximum; volumes in pp):", "",
            *markdown_table(rows), "", *markdown_table(gap_rows(f))]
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


def detection_figure(curves: dict, path, rate: float = 0.9):
    """Detection rate against strength (a multiple of the reference; its magnitude for a
    reversed effect), one panel per candidate and one line per direction and shape (keys
    ``"<name>"``, ``"<name> (reversed)"``, ``"<name>, shape x<f>"``), with the ``rate`` the
    limits are read at."""
    matplotlib.use("Agg")
    panels = {}
    for key, pts in curves.items():
        if pts:
            name, _, shape = key.partition(", shape ")
            base = name.removesuffix(" (reversed)")
            label = ("reversed" if name != base else "reference shape") if not shape else f"shape {shape.replace('x', '×')}"
            panels.setdefault(base, []).append((label, pts))
    for base, lines in panels.items():           # a direction, not a shape, where one is reversed
        if any(label == "reversed" for label, _ in lines):
            panels[base] = [("forward" if label == "reference shape" else label, pts) for label, pts in lines]
    n = max(len(panels), 1)
    cols = min(n, 2)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False, sharey=True)
    for ax, (base, lines) in zip(axes.flat, panels.items()):
        for i, (label, pts) in enumerate(lines):
            ax.plot([abs(p["factor"]) for p in pts], [p["rate"] for p in pts], "o-", label=label,
                    ms=6 - i, lw=1.5)
        ax.axhline(rate, color="0.5", ls="--", lw=1)
        ax.set_xscale("log")
        ticks = sorted({abs(p["factor"]) for _, pts in lines for p in pts})
        ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
        ax.minorticks_off()
        ax.set_ylim(-0.03, 1.03)
        ax.set_title(base, fontsize=10)
        ax.legend(fontsize=7, loc="lower right")
    for ax in axes.flat[len(panels):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("strength (× the candidate's reference)")
    for ax in axes[:, 0]:
        ax.set_ylabel("named correctly (share of seeds)")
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
