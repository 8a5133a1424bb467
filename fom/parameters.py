"""Validated material parameters of the oocyte model (Table 1 of Stracuzzi et al.).

Values are held in SI units under the paper's names; :meth:`Parameters.solver` gives
them in the solver's unit system (see :mod:`oomech.fom.units`). A parameter set is
immutable: :meth:`Parameters.replace` derives a changed copy.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path

import tomllib

from oomech.errors import InputError
from oomech.fom import units


@dataclasses.dataclass(frozen=True)
class Spec:
    name: str
    default: float
    unit: str              # SI unit, a key of units.TO_SOLVER
    lower: float = -math.inf
    upper: float = math.inf
    lower_open: bool = True
    upper_open: bool = True
    integer: bool = False
    even: bool = False
    allow_inf: bool = False
    description: str = ""

    def range_text(self) -> str:
        lo = "(" if self.lower_open else "["
        hi = ")" if self.upper_open else "]"
        txt = f"{lo}{_fmt(self.lower)}, {_fmt(self.upper)}{hi}"
        if self.even:
            txt = f"even integer in {txt}"
        elif self.integer:
            txt = f"integer in {txt}"
        return txt + (f" {self.unit}" if self.unit not in ("1",) else "")

    def check(self, value) -> float | int:
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise InputError(self.name, f"must be a number in {self.range_text()}, got {value!r}")
        if math.isnan(v) or (math.isinf(v) and not self.allow_inf):
            raise InputError(self.name, f"must be finite and in {self.range_text()}, got {value!r}")
        allowed_inf = self.allow_inf and v == math.inf
        bad_lo = v < self.lower or (self.lower_open and v == self.lower)
        bad_hi = not allowed_inf and (v > self.upper or (self.upper_open and v == self.upper))
        if bad_lo or bad_hi:
            raise InputError(self.name, f"allowed range is {self.range_text()}, got {value!r}")
        if self.integer:
            if v != int(v):
                raise InputError(self.name, f"must be an {self.range_text()}, got {value!r}")
            v = int(v)
            if self.even and v % 2:
                raise InputError(self.name, f"must be an {self.range_text()}, got {value!r}")
        return v


def _fmt(x: float) -> str:
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:g}"


_INF = math.inf
#: Table 1 (SI units), fibre-orientation fit (Eq. 6, Fig. 5) and the compaction barrier.
SPECS: dict[str, Spec] = {s.name: s for s in [
    # zona pellucida, solid matrix and fibres (Eq. 8-12)
    Spec("phi_s_ref", 0.1, "1", 0.0, 1.0, description="reference solid volume fraction of the ZP"),
    Spec("q", 0.49558, "1", 0.0, _INF, description="exponent scaling of the exponential energy"),
    Spec("c0", 16.45e3, "Pa", 0.0, _INF, description="stiffness scale of the ZP matrix"),
    Spec("c1", 0.60281, "1", 0.0, _INF, lower_open=False, description="isotropic matrix weight"),
    Spec("c2", 0.26454, "1", 0.0, _INF, description="volumetric exponent of the matrix"),
    Spec("c3", 1.0523, "1", 0.5, _INF, description="fibre exponent (2 c3 > 1 for a C1 fibre law)"),
    Spec("c_f", 113.68, "1", 0.0, _INF, lower_open=False, description="equilibrium fibre weight"),
    Spec("c_fd", 142.5, "1", 0.0, _INF, lower_open=False, description="non-equilibrium fibre weight"),
    Spec("nu", 2.1978e6, "Pa s", 0.0, _INF, allow_inf=True, description="fibre viscosity (inf: elastic)"),
    Spec("beta", -156.0, "1", description="stretch sensitivity of the fibre inelastic rate (Eq. 12)"),
    # permeability (Eq. 14)
    Spec("k_ref", 6.6207e-13, "m4 N-1 s-1", 0.0, _INF, description="reference hydraulic conductivity"),
    Spec("alpha1", 0.7361, "1", 0.0, _INF, lower_open=False, description="Holmes-Mow porosity exponent"),
    Spec("alpha2", 5.4603, "1", 0.0, _INF, lower_open=False, description="Holmes-Mow exponential coefficient"),
    Spec("k_ratio", 1.0, "1", 0.0, _INF, description="through-thickness / in-plane conductivity "
         "(candidate effect: anisotropic permeability; 1 = isotropic, the paper)"),
    Spec("mu_f", 0.0, "1", 0.0, _INF, lower_open=False, description="Coulomb friction coefficient at the plates "
         "and the sphere (candidate effect; 0 = frictionless, the paper)"),
    Spec("slip_reg", 5e-8, "m", 0.0, _INF, description="slip over which the regularised Coulomb friction "
         "builds up (tanh law)"),
    Spec("op_visc_modulus", 0.0, "Pa", 0.0, _INF, lower_open=False, description="shear modulus of a Maxwell "
         "branch on the ooplasm's isochoric response (candidate effect; 0 = elastic ooplasm, the paper)"),
    Spec("op_visc_time", 10.0, "s", 0.0, _INF, description="relaxation time of the ooplasm Maxwell branch"),
    Spec("damage_max", 0.0, "1", 0.0, 1.0, lower_open=False, upper_open=True, description="maximum Mullins-type "
         "softening of the zona matrix (candidate effect; 0 = no damage, the paper)"),
    Spec("damage_energy", 1e3, "Pa", 0.0, _INF, description="energy scale of the zona damage "
         "d = d_max (1 - exp(-Psi_max / Psi_d))"),
    # ooplasm (Eq. 15)
    Spec("c_op", 1.0, "Pa", 0.0, _INF, lower_open=False, description="ooplasm shear-like modulus c"),
    Spec("kappa_op", 1e9, "Pa", 0.0, _INF, description="ooplasm bulk modulus kappa"),
    # discretisation of the fibre distribution (Eq. 5)
    Spec("N", 32, "1", 2, _INF, lower_open=False, integer=True, even=True,
         description="number of fibre families"),
    # fibre inclination fit theta(t^) (Eq. 6)
    Spec("theta_a", -14.36, "1", description="sigmoid offset a of Eq. 6"),
    Spec("theta_b", 22.87, "1", description="sigmoid slope b of Eq. 6"),
    Spec("gamma_1", 4.641, "deg", 0.0, 90.0, lower_open=False, upper_open=False, description="gamma' of Eq. 6"),
    Spec("gamma_2", 88.12, "deg", 0.0, 90.0, lower_open=False, upper_open=False, description="gamma'' of Eq. 6"),
    # compaction barrier U(J) (not specified by the paper; see oomech.fom.barrier)
    Spec("c_U", 16.45e3, "Pa", 0.0, _INF, lower_open=False, description="compaction barrier modulus"),
    Spec("xi_U", 0.05, "1", 0.0, 1.0, description="barrier onset as fraction of the pore space, (J-phi)/(1-phi)"),
]}


class Parameters(Mapping):
    """An immutable, validated parameter set (SI values, the paper's names)."""

    __slots__ = ("_values",)

    def __init__(self, values: Mapping | None = None, /, **overrides):
        merged = {name: spec.default for name, spec in SPECS.items()}
        given = dict(values or {})
        given.update(overrides)
        unknown = sorted(set(given) - set(SPECS))
        if unknown:
            raise InputError(unknown[0], f"unknown parameter; known names: {', '.join(SPECS)}")
        for name, value in given.items():
            merged[name] = SPECS[name].check(value)
        object.__setattr__(self, "_values", merged)

    # Mapping protocol
    def __getitem__(self, name):
        return self._values[name]

    def __iter__(self):
        return iter(self._values)

    def __len__(self):
        return len(self._values)

    def __getattr__(self, name):
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(name) from None

    def __setattr__(self, name, value):
        raise AttributeError("Parameters are immutable; use .replace(name=value)")

    def __repr__(self):
        diff = {k: v for k, v in self._values.items() if v != SPECS[k].default}
        return f"Parameters({', '.join(f'{k}={v!r}' for k, v in diff.items())})"

    def __eq__(self, other):
        return isinstance(other, Parameters) and self._values == other._values

    def __hash__(self):
        return hash(tuple(sorted(self._values.items())))

    @classmethod
    def default(cls) -> "Parameters":
        """Table 1 of the paper."""
        return cls()

    def replace(self, **changes) -> "Parameters":
        return Parameters(self._values, **changes)

    @classmethod
    def from_toml(cls, path: str | Path, **overrides) -> "Parameters":
        """Load SI values from a TOML file (top-level keys or a ``[parameters]`` table)."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise InputError("params", f"file not found: {path}") from None
        except tomllib.TOMLDecodeError as exc:
            raise InputError("params", f"{path} is not valid TOML: {exc}") from None
        if "parameters" in data:
            data = data["parameters"]
        nested = [k for k, v in data.items() if isinstance(v, dict)]
        if nested:
            raise InputError(nested[0], "unexpected table; parameters are plain 'name = value' entries")
        return cls(data, **overrides)

    def to_toml(self) -> str:
        lines = ["# oomech parameters, SI units (names as in Stracuzzi et al., Table 1)", "[parameters]"]
        for name, value in self._values.items():
            lines.append(f"{name} = {_toml_value(value)}  # {SPECS[name].unit}")
        return "\n".join(lines) + "\n"

    def as_dict(self) -> dict:
        return dict(self._values)

    def solver(self) -> dict:
        """Values converted to the solver's unit system (µm, µN, s)."""
        return {name: (v if SPECS[name].integer else units.to_solver(v, SPECS[name].unit))
                for name, v in self._values.items()}


def _toml_value(v) -> str:
    if isinstance(v, int):
        return str(v)
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(float(v))


def parse_assignments(items) -> dict:
    """Parse ``NAME=VALUE`` strings (``--set``) into a dict; values validated later."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise InputError("--set", f"expected NAME=VALUE, got {item!r}")
        name, value = item.split("=", 1)
        name = name.strip()
        if name not in SPECS:
            raise InputError(name, f"unknown parameter; known names: {', '.join(SPECS)}")
        out[name] = value.strip()
    return out
