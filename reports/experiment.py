"""The report of a lab's own experiment (``oomech pipeline --data``): one self-contained
HTML page and the same content as Markdown."""
from __future__ import annotations

import html
from pathlib import Path

from oomech.io import atomic_path
from oomech.reports import discrepancy as discrepancy_report
from oomech.reports.html import CSS, _img, _table, discrepancy_evidence, estimate_rows, quality_rows
from oomech.reports.tables import markdown_table


def sensitivity_rows(sens) -> list:
    return [{"parameter": n, "share of the local sensitivity": f"{100 * s:.1f} %"} for n, s in sens["share"].items()]


def markdown(summary) -> str:
    table = markdown_table
    out = [f"# Experiment: {summary['folder']}", "",
           f"Route: **{summary['route']}** ({summary['route_reason']}); mesh {summary['mesh']}; "
           f"{summary['total_seconds']:.0f} s in all.", "", "## Estimates", "", *table(estimate_rows(summary["estimates"])),
           "", "## Fit (FOM at the estimate)", "", *table(quality_rows(summary.get("quality"))), "",
           "![fit](calibration/fit.png)", "", f"## Sensitivity ({summary['sensitivity']['kind']})", "",
           *table(sensitivity_rows(summary["sensitivity"]))]
    pairs = summary["sensitivity"]["correlated_pairs"]
    if pairs:
        out += ["", "Correlated at |r| ≥ 0.95: " + ", ".join(f"{p['a']}–{p['b']} ({p['r']:+.2f})" for p in pairs)]
    out += ["", "## Validation (FOM at the estimate, files not fitted)", "",
            *table(quality_rows(summary["validation"]))]
    d = summary.get("discrepancy")
    out += ["", "## Discrepancy", "", f"**{d['answer']}**: {d['reason']} ([details](discrepancy/discrepancy.md))"
            if d else "(not run: needs two or more protocols)"]
    if d and d.get("scores"):
        out += ["", discrepancy_report.evidence_sentence(d), "", *table(discrepancy_report.evidence_rows(d))]
        if discrepancy_report.proposal_sentence(d):
            out += ["", discrepancy_report.proposal_sentence(d), "", *table(discrepancy_report.proposal_rows(d))]
    return "\n".join(out) + "\n"


def write(out_dir, summary) -> Path:
    """``OUT/report.md`` and ``OUT/report.html`` (figures embedded)."""
    out = Path(out_dir)
    with atomic_path(out / "report.md") as tmp:
        Path(tmp).write_text(markdown(summary))
    e = html.escape
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>oomech experiment</title><style>{CSS}</style>"
             "</head><body>", f"<h1>Experiment: {e(summary['folder'])}</h1>",
             f"<p>Route: <b>{e(summary['route'])}</b> ({e(summary['route_reason'])}); mesh {e(summary['mesh'])}; "
             f"{summary['total_seconds']:.0f} s in all.</p>",
             "<h2>Files</h2>", _table([{"name": k, **v} for k, v in summary["files"].items()]),
             "<h2>Estimates</h2>", _table(estimate_rows(summary["estimates"])),
             "<h2>Fit: the FOM at the estimate</h2>", _table(quality_rows(summary.get("quality"))),
             _img(out / "calibration" / "fit.png", "data and the FOM at the estimate, residuals below"),
             f"<h2>Sensitivity ({e(summary['sensitivity']['kind'])})</h2>",
             _table(sensitivity_rows(summary["sensitivity"])),
             "<h2>Validation: the FOM at the estimate on files not fitted</h2>",
             _table(quality_rows(summary["validation"]))]
    d = summary.get("discrepancy")
    parts.append("<h2>Discrepancy</h2>")
    if d:
        parts += [f"<p><b>{e(d['answer'])}</b>: {e(d['reason'])}</p>"]
        parts += discrepancy_evidence(d)
        parts.append(_img(out / "discrepancy" / "gap.png", "gap between data and model, before and after the addition"))
    else:
        parts.append("<p>(not run: needs two or more protocols)</p>")
    parts.append("</body></html>")
    with atomic_path(out / "report.html") as tmp:
        Path(tmp).write_text("\n".join(parts))
    return out / "report.html"
