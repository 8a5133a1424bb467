"""The self-contained HTML report of a pipeline run (figures embedded as data URIs) and
its JSON of metrics."""
from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import numpy as np

from oomech import io
from oomech.fom.parameters import SPECS
from oomech.io import atomic_path
from oomech.reports import discrepancy as discrepancy_report
from oomech.reports.calibration import pairs_sentence

ROOT = Path(__file__).resolve().parent.parent

CSS = """body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}
table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #bbb;padding:3px 8px;font-size:0.9em}
th{background:#eee}img{max-width:100%;border:1px solid #ddd}.na{color:#a33}h2{border-bottom:1px solid #ccc}
tr.fail td{background:#fbe3e3;color:#a33;font-weight:bold}table{display:block;overflow-x:auto;max-width:100%}"""


def _img(path, alt):
    p = Path(path)
    if not p.exists():
        return f'<p class="na">figure {html.escape(p.name)} missing</p>'
    data = base64.b64encode(p.read_bytes()).decode()
    return f'<figure><img alt="{html.escape(alt)}" src="data:image/png;base64,{data}"><figcaption>{html.escape(alt)}</figcaption></figure>'


def _table(rows, cols=None, fail=None):
    """An HTML table of ``rows`` (dicts); rows where ``fail(row)`` is true are highlighted."""
    if not rows:
        return "<p>(none)</p>"
    cols = cols or list(dict.fromkeys(k for r in rows for k in r))
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in cols)
    body = "".join(("<tr class='fail'>" if fail is not None and fail(r) else "<tr>")
                   + "".join(f"<td>{_fmt(r.get(c, ''))}</td>" for c in cols) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def discrepancy_evidence(d) -> list:
    """HTML of a discrepancy finding's evidence table and, where ambiguous, the proposed
    experiment (nothing for a finding without scores)."""
    if not d.get("scores"):
        return []
    out = [f"<p>{html.escape(discrepancy_report.evidence_sentence(d))}</p>", _table(discrepancy_report.evidence_rows(d))]
    if discrepancy_report.proposal_sentence(d):
        out += [f"<p><b>{html.escape(discrepancy_report.proposal_sentence(d))}</b></p>",
                _table(discrepancy_report.proposal_rows(d))]
    return out


def _sig(v, digits: int = 4) -> str:
    """``digits`` significant digits: positional between 1e-3 and 1e5 (21530, 0.9997),
    else a short exponent (3.285e6, 6.506e-13)."""
    v = float(v)
    if v == 0 or not np.isfinite(v):
        return str(v if v else 0)
    if 1e-3 <= abs(v) < 1e5:
        return np.format_float_positional(v, precision=digits, unique=False, fractional=False, trim="-")
    m, e = f"{v:.{digits - 1}e}".split("e")
    return f"{m.rstrip('0').rstrip('.')}e{int(e)}"


def estimate_rows(estimates, truth=None) -> list:
    """Estimate, 95 % interval, unit and (where known) the truth side by side, rounded to
    four significant digits; ``covers truth`` says whether the interval holds it."""
    truth = truth or {}
    rows = []
    for e in estimates:
        n = e["name"]
        iv = e.get("interval95") or e.get("interval_95")
        row = {"parameter": n, "unit": SPECS[n].unit if n in SPECS else "", "estimate": _sig(float(e["value"]))}
        if n in truth:
            row["truth"] = _sig(float(truth[n]))
        if iv:
            row["95 % interval"] = f"[{_sig(float(iv[0]))}, {_sig(float(iv[1]))}]"
            if n in truth:
                row["covers truth"] = "yes" if float(iv[0]) <= float(truth[n]) <= float(iv[1]) else "no"
        row["status"] = e.get("status", "")
        rows.append(row)
    return rows


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.4g}"
    return html.escape(str(v))


#: fit-quality keys (calibration.objective.fit_quality) -> (column, factor)
QUALITY = {"r2_force": ("force R²", 1.0), "force_nrmse": ("force NRMSE (%)", 100.0),
           "force_max_error": ("force max error (% of peak)", 100.0), "r2_volume_zp": ("ZP volume R²", 1.0),
           "volume_zp_max_error_pp": ("ZP volume max error (pp)", 1.0)}
MODEL_NAMES = {"fom": "FOM", "surrogate": "surrogate", "rom": "POD ROM", "truth": "FOM at the truth"}


def quality_rows(quality) -> list:
    """One row per protocol of a fit-quality table (tag -> objective.fit_quality entry)."""
    return [{"protocol": k, **{col: _sig(f * float(q[key])) for key, (col, f) in QUALITY.items() if key in q}}
            for k, q in (quality or {}).items()]


def validation_rows(protocols) -> list:
    """One row per (protocol, model): the fit quality with units, four significant digits."""
    rows = []
    for k, e in protocols.items():
        for model, name in MODEL_NAMES.items():
            q = e.get(model)
            if not q:
                continue
            row = {"protocol": k, "role": e.get("role", ""), "model": name}
            row.update({col: _sig(f * float(q[key])) for key, (col, f) in QUALITY.items() if key in q})
            rows.append(row)
    return rows


def metrics(state) -> dict:
    """The flat metrics of a run (also written as report.json)."""
    m = {"preset": state.get("preset")}
    s = state.get("surrogate", {}).get("test", {})
    m["surrogate.force_nrmse"] = s.get("force_nrmse")
    m["surrogate.force_max_error"] = s.get("force_max_error")
    m["surrogate.volume_zp_max_error_pp"] = s.get("volume_zp_max_error_pp")
    c = state.get("calibrate", {}).get("table", {})
    rows = c.get("rows", [])
    if rows:
        m["calibration.fom_r2_force"] = rows[0].get("fom.r2_force")
        m["calibration.fom_r2_volume_zp"] = rows[0].get("fom.r2_volume_zp")
        m["calibration.seconds"] = c.get("seconds", {}).get("search", 0.0) + c.get("seconds", {}).get("uncertainty", 0.0)
    sp = state.get("speed", {})
    m["surrogate.speedup"] = sp.get("speedup")
    m["fom.seconds_relaxation_" + sp.get("mesh", "coarse")] = sp.get("fom_seconds_relaxation")
    for k, v in state.get("validate", {}).get("protocols", {}).items():
        for model in ("fom", "surrogate", "rom", "truth"):
            for kk, vv in v.get(model, {}).items():
                m[f"validation.{k}.{model}.{kk}" if model != "fom" else f"validation.{k}.{kk}"] = vv
    m["rom"] = state.get("rom", {}).get("status", "")
    m["discrepancy"] = state.get("discrepancy", {}).get("answer", state.get("discrepancy", {}).get("status", ""))
    return m


def write_report(out, state, preset="") -> Path:
    out = Path(out)
    state = dict(state, preset=preset or state.get("preset"))
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>oomech report</title><style>{CSS}</style></head><body>",
             f"<h1>oomech report ({html.escape(str(state.get('preset')))} preset)</h1>",
             "<p>Full model (FOM) → campaign → surrogate → screening → calibration on synthetic measurements "
             "→ FOM verification → validation predictions.</p>"]
    ds = state.get("dataset", {})
    parts += ["<h2>Dataset</h2>", f"<p>campaign {html.escape(str(ds.get('campaign', '?')))} "
              f"(sha {ds.get('sha', '?')}), {ds.get('usable_samples', '?')} usable samples; FOM solver table "
              f"{html.escape(json.dumps(ds.get('solver') or {}))} ({{}}: the defaults), also used for the "
              "synthetic data and every FOM run below.</p>"]
    rom = state.get("rom", {})
    parts += ["<h2>Reduced-order model</h2>", f"<p>{html.escape(rom.get('status', ''))}</p>"]
    if rom.get("test"):
        parts.append(_table([{"metric": k, "value": v} for k, v in rom["test"].items() if not isinstance(v, dict)]))
        parts.append(f"<p>modes {html.escape(json.dumps(rom.get('modes')))}, {rom.get('n_train')} training samples, "
                     f"online time with fields {rom.get('seconds_online_with_fields', float('nan')) * 1e3:.2f} ms.</p>")
    s = state.get("surrogate", {})
    parts += ["<h2>Surrogate (held-out test split)</h2>",
              _table([{"metric": k, "value": v} for k, v in s.get("test", {}).items() if not isinstance(v, dict)]),
              _table([{"protocol": k, **v} for k, v in s.get("test", {}).get("per_protocol", {}).items()])]
    if (out / "surrogate" / "learning.png").exists():
        parts.append(_img(out / "surrogate" / "learning.png", "surrogate learning curves"))
    elif s.get("reused"):
        parts.append(f"<p>Committed model reused: {html.escape(s['reused'])}.</p>")
    sc = state.get("screen", {})
    sob = sc.get("ranking_sobol", {})
    parts += ["<h2>Screening (Morris and Sobol, surrogate)</h2>",
              _table([{"observable": k, "influential (Morris μ* > 5 % of the largest)": ", ".join(v),
                       "influential (Sobol ST > 0.05)": ", ".join(sob.get(k, []))}
                      for k, v in sc.get("ranking", {}).items()]),
              _img(out / "screen" / "screening.png", "Morris μ* and σ (top row), Sobol S1 and ST (bottom row) per "
                                                      "observable")]
    c = state.get("calibrate", {}).get("table", {})
    parts += ["<h2>Calibration (compression relaxation, Eq. 16)</h2>",
              f"<p>{html.escape(c.get('method', ''))}; truth of the synthetic data: "
              f"{html.escape(json.dumps(state.get('synth', {}).get('truth', {})))}</p>",
              _table(estimate_rows(c.get("estimates", []), state.get("synth", {}).get("truth", {}))),
              "<p>sd of ln(value) by source (data, surrogate, numerical, mesh):</p>",
              _table([{k: e.get(k, "") for k in ("name", "sd_log", "sd_log_data", "sd_log_surrogate",
                                                 "sd_log_numerical", "sd_log_mesh")}
                      for e in c.get("estimates", [])]),
              _table(c.get("rows", [])), _img(out / "calibrate" / "fit.png", "fit: data, surrogate, FOM")]
    if c.get("correlated_pairs"):
        parts.append(f"<p>{html.escape(pairs_sentence(c['correlated_pairs']))}</p>")
    td = c.get("time_discretisation_force_error_rms") or {}
    if td:
        parts.append("<p>sd_log adds the data (Laplace), surrogate (ensemble members) and numerical parts; the "
                     "numerical part is the effect of the FOM's time-discretisation error at the estimate "
                     "(Richardson from bisected steps), whose force RMS is "
                     + ", ".join(f"{html.escape(k)} {v:.2f}" for k, v in td.items())
                     + " times the residual RMS.</p>")
    md = c.get("mesh_discretisation") or {}
    if md:
        parts.append(f"<p>sd_log_mesh is the effect of the FOM's mesh-discretisation error at the estimate "
                     f"({html.escape(md['mesh'])} mesh against {html.escape(md['finer'])} on the same steps), "
                     "whose force RMS is "
                     + ", ".join(f"{html.escape(k)} {v:.2f}" for k, v in md["force_error_rms"].items())
                     + " times the residual RMS.</p>")
    if c.get("refined"):
        parts.append(f"<p>The surrogate–FOM gap exceeded the tolerance; refined with {len(c.get('refinement', [])) - 1} "
                     "FOM-in-the-loop iteration(s).</p>")
    steps = [st for st in c.get("polish", []) if st.get("accepted")]
    if steps:
        parts.append(f"<p>Then {len(steps)} step(s) on the FOM itself ({html.escape(steps[0].get('model', ''))}; χ² "
                     f"{steps[0]['chi2_before']:.6g} → {steps[-1]['chi2_after']:.6g}); the intervals come from "
                     "the FOM's Jacobian.</p>")
    v = state.get("validate", {}).get("protocols", {})
    rows = validation_rows(v)
    parts += ["<h2>Every protocol at the calibrated parameters: data, FOM, surrogate, POD ROM</h2>",
              "<p>The fitted protocol and the predicted (validation) ones; the ROM appears where its "
              "protocol is covered. Columns: force vs time, force vs δ, ZP volume. On synthetic data, "
              "<code>truth.*</code> is the FOM at the parameters the virtual oocytes scatter around, at "
              "the data's mean geometry: the agreement a perfect calibration would reach, limited by "
              "specimen scatter and sensor noise. A prediction close to it is as good as these data "
              "allow.</p>",
              _table(rows),
              _img(out / "validate" / "validation.png", "per protocol: data, FOM, surrogate, ROM (force vs time, force vs delta, ZP volume)")]
    sp = state.get("speed", {})
    parts += ["<h2>Speed (measured in this run)</h2>", _table([sp]) if sp else ""]
    parts += ["<h2>J field</h2>", _img(out / "fields" / "J.png", "J at the end of the ramp, calibrated parameters")]
    dsc = state.get("discrepancy", {})
    parts += ["<h2>Discrepancy</h2>"]
    if "answer" in dsc:
        parts += [f"<p>{html.escape(dsc.get('case', ''))}: <b>{html.escape(dsc['answer'])}</b> — "
                  f"{html.escape(dsc['reason'])}</p>"]
        parts += discrepancy_evidence(dsc)
        parts += [_table(dsc.get("gap", [])),
                  _img(out / "discrepancy" / "gap.png", "systematic gap before and after the addition")]
    else:
        parts.append(f"<p class='na'>{html.escape(dsc.get('status', 'not run'))}</p>")
    ver = ROOT / "docs" / "verification" / "verification.json"
    if ver.exists():
        vj = json.loads(ver.read_text())
        checks = vj.get("checks", vj if isinstance(vj, list) else [])
        rows = [{"check": ch.get("name"), "value": ch.get("value"), "limit": ch.get("limit"), "passed": ch.get("passed")}
                for ch in checks if isinstance(ch, dict)]
        failed = sum(r["passed"] is False for r in rows)
        parts += ["<h2>FOM verification studies (committed report)</h2>",
                  f"<p class='{'na' if failed else ''}'>{failed} of {len(rows)} checks failed"
                  f"{' (highlighted)' if failed else ''}.</p>",
                  _table(rows, fail=lambda r: r.get("passed") is False)]
    # a render check (used by the tests in headless Chromium): count the figures that decoded
    parts.append("<script>window.addEventListener('load',function(){var im=document.images,ok=0;"
                 "for(var i=0;i<im.length;i++){if(im[i].complete&&im[i].naturalWidth>0)ok++;}"
                 "document.body.setAttribute('data-images-total',im.length);"
                 "document.body.setAttribute('data-images-loaded',ok);});</script>")
    parts.append("</body></html>")
    path = out / "report.html"
    with atomic_path(path) as tmp:
        Path(tmp).write_text("\n".join(parts))
    io.write_json(metrics(state), out / "report.json")
    return path
