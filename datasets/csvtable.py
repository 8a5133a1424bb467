"""Reading a lab's CSV exports: columns named ``<quantity>_<unit>``, converted to the
workbench's units, every refusal naming the file, the line and the column.

A column header names its quantity and unit (``time_ms``, ``force_mN``); columns of other
quantities are ignored (and listed). Lines starting with ``#`` and blank lines are skipped.
"""
from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np

from oomech.errors import InputError

#: unit -> factor to the workbench's unit (s, uN, um); the first unit is the workbench's
UNITS = {"time": {"s": 1.0, "ms": 1e-3, "min": 60.0},
         "force": {"uN": 1.0, "µN": 1.0, "mN": 1e3, "nN": 1e-3, "N": 1e6},
         "length": {"um": 1.0, "µm": 1.0, "mm": 1e3, "nm": 1e-3}}


@dataclasses.dataclass(frozen=True)
class Table:
    path: Path
    columns: dict             # name -> list of raw strings
    lines: list               # file line number of each row (1-based)
    ignored: tuple            # headers not asked for

    def __len__(self):
        return len(self.lines)

    def where(self, row: int, column: str) -> str:
        return f"{self.path}: line {self.lines[row]}, column {column}"


def read(path, field: str = "file") -> Table:
    """The rows of a CSV file with a header line (InputError naming the file otherwise)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(str(path), "file not found")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(str(path), f"not a readable text (CSV) file: {exc}") from None
    rows = [(i + 1, line) for i, line in enumerate(text.splitlines()) if line.strip() and not line.lstrip().startswith("#")]
    if not rows:
        raise InputError(str(path), "empty: expected a header line and data rows")
    try:
        parsed = list(csv.reader([line for _, line in rows]))
    except csv.Error as exc:
        raise InputError(str(path), f"not a CSV file: {exc}") from None
    header = [h.strip() for h in parsed[0]]
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise InputError(f"{path}: line {rows[0][0]}", f"column {dup!r} appears twice")
    if len(parsed) < 2:
        raise InputError(str(path), "no data rows after the header")
    cols = {h: [] for h in header}
    for (lineno, _), cells in zip(rows[1:], parsed[1:]):
        if len(cells) != len(header):
            raise InputError(f"{path}: line {lineno}", f"{len(cells)} cells, the header has {len(header)}")
        for h, c in zip(header, cells):
            cols[h].append(c.strip())
    return Table(path, cols, [n for n, _ in rows[1:]], ())


def quantity_column(table: Table, quantity: str, kind: str | None = None, required: bool = True):
    """(header, factor to the workbench's unit) of the one column of ``quantity`` (its
    header ``quantity_unit``; ``kind`` names the unit family, default the quantity)."""
    units = UNITS[kind or quantity]
    found = [h for h in table.columns if h == quantity or h.startswith(quantity + "_")]
    allowed = ", ".join(f"{quantity}_{u}" for u in units)
    if not found:
        if required:
            raise InputError(str(table.path), f"missing column for {quantity}: expected one of {allowed}")
        return None, None
    if len(found) > 1:
        raise InputError(str(table.path), f"more than one column for {quantity}: {', '.join(found)}; keep one")
    h = found[0]
    unit = h[len(quantity) + 1:]
    if unit not in units:
        raise InputError(f"{table.path}: column {h}", f"unit {unit or '(none)'!r} not known; allowed: {allowed}")
    return h, units[unit]


def numbers(table: Table, header: str, factor: float = 1.0, low: float = -math.inf, high: float = math.inf,
            what: str = "a number") -> np.ndarray:
    """The column as floats times ``factor``, each finite and in [low, high] after
    conversion (InputError naming the line and column of the first that is not)."""
    out = np.empty(len(table))
    for i, c in enumerate(table.columns[header]):
        try:
            v = float(c) * factor
        except ValueError:
            raise InputError(table.where(i, header), f"expected {what}, got {c!r}") from None
        if not (math.isfinite(v) and low <= v <= high):
            raise InputError(table.where(i, header), f"expected {what}, got {c!r}")
        out[i] = v
    return out


def labels(table: Table, header: str = "specimen") -> list:
    if header not in table.columns:
        raise InputError(str(table.path), f"missing column {header!r} (the specimen of each row)")
    out = table.columns[header]
    for i, c in enumerate(out):
        if not c:
            raise InputError(table.where(i, header), "empty specimen label")
    return out
