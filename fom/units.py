"""The solver's unit system and the only place where SI values are converted to it.

Solver units: length µm, force µN, time s. Derived: stress 1 µN/µm² = 1 MPa,
viscosity MPa·s, hydraulic conductivity µm⁴ µN⁻¹ s⁻¹, energy µN·µm = pJ.
These keep the Table 1 values within a few orders of magnitude of one.
"""
from __future__ import annotations

#: factor converting a value in the SI unit (key) to the solver unit
TO_SOLVER = {
    "1": 1.0,
    "deg": 1.0,
    "Pa": 1e-6,            # -> MPa = µN/µm²
    "Pa s": 1e-6,          # -> MPa s
    "m": 1e6,              # -> µm
    "s": 1.0,
    "N": 1e6,              # -> µN
    "m4 N-1 s-1": 1e18,    # m⁴/(N s) -> µm⁴/(µN s): 1e24 / 1e6
}


def to_solver(value: float, si_unit: str) -> float:
    return value * TO_SOLVER[si_unit]
