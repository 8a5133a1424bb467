"""Markdown report of the FOM verification suite (``oomech verify``)."""
from __future__ import annotations


def markdown(result: dict) -> str:
    lines = ["# oomech FOM verification", "",
             f"Mode: {'quick (coarse)' if result['quick'] else 'full'}; "
             f"overall: {'PASSED' if result['passed'] else 'FAILED'}", "",
             "| check | value | limit | passed | what |", "| --- | --- | --- | --- | --- |"]
    for c in result["checks"]:
        what = c["description"].replace("|", "\\|")
        lines.append(f"| {c['name']} | {c['value']:.4g} | {c['limit']:.4g} | {'yes' if c['passed'] else 'NO'} | {what} |")
    lines += ["", "## Runs", "", "| run | quantity | value |", "| --- | --- | --- |"]
    for run, vals in result["runs"].items():
        for k, v in vals.items():
            lines.append(f"| {run} | {k} | {v:.5g} |" if isinstance(v, float) else f"| {run} | {k} | {v} |")
    lines += ["", "## Beside the paper", ""]
    for k, v in result["paper"].items():
        lines.append(f"- {k}: paper {v}")
    lines += ["", "## Details", ""]
    for c in result["checks"]:
        if c["details"]:
            lines.append(f"- **{c['name']}**: " + ", ".join(f"{k} = {_fmt(v)}" for k, v in c["details"].items()))
    return "\n".join(lines) + "\n"


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.5g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {_fmt(x)}" for k, x in v.items()) + "}"
    return str(v)
