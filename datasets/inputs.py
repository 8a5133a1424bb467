"""The inputs every model shares: Table 1's parameters and the geometry (D, t_zp, um),
with their default values. Surrogates, ROMs and calibration fill what a caller leaves out
from here."""
from __future__ import annotations

from oomech.fom.mesh import Geometry
from oomech.fom.parameters import SPECS, Parameters

GEOMETRY_NAMES = ("D", "t_zp")


def known(name: str) -> bool:
    """Whether ``name`` is a Table 1 parameter or a geometry input."""
    return name in SPECS or name in GEOMETRY_NAMES


def defaults(names) -> dict:
    """name -> default value (Table 1 in SI, geometry in um) for each of ``names``."""
    p, g = Parameters(), Geometry()
    return {n: getattr(g, n) if n in GEOMETRY_NAMES else float(p[n]) for n in names}
