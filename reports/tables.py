"""Tables of row dicts, rendered once for every report: Markdown here, HTML in
:mod:`oomech.reports.html`."""
from __future__ import annotations


def markdown_table(rows, cols=None) -> list:
    """The lines of a Markdown table of ``rows`` (dicts; columns in first-seen order
    unless ``cols`` names them); ``["(none)"]`` for no rows."""
    if not rows:
        return ["(none)"]
    cols = cols or list(dict.fromkeys(k for r in rows for k in r))
    return ["| " + " | ".join(map(str, cols)) + " |", "|" + "---|" * len(cols)] + \
        ["| " + " | ".join(str(r.get(c, "")) for c in cols) + " |" for r in rows]
