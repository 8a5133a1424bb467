"""The library of candidate physical effects (MODEL.md §8: the authors' own candidates plus
contact friction and permeability anisotropy). Each is an optional FOM extension whose
zero setting is the paper's model; its strength s maps to the FOM parameter it switches
on (s = 1 is a moderate reference strength). A candidate is a family: its shape
parameters (a relaxation time, an energy scale, a slip length) are fitted with the strength
over stated ranges, from the FOM's signatures at log-spaced nodes across them."""
from __future__ import annotations

import dataclasses

import numpy as np

from oomech.errors import InputError
from oomech.fom.parameters import Parameters


@dataclasses.dataclass(frozen=True)
class Shape:
    """A shape parameter of a candidate family, fitted on a log scale over [low, high]
    (SI) from the FOM's signatures at ``nodes`` log-spaced values (ends included)."""
    parameter: str
    low: float
    high: float
    nodes: int = 3

    def __post_init__(self):
        if not (0.0 < self.low < self.high) or self.nodes < 1:
            raise InputError(f"shape {self.parameter}", f"needs 0 < low < high and nodes >= 1, got "
                             f"[{self.low:g}, {self.high:g}], {self.nodes}")

    def grid(self) -> np.ndarray:
        """The nodes' values (SI)."""
        if self.nodes == 1:
            return np.array([np.sqrt(self.low * self.high)])
        return np.geomspace(self.low, self.high, self.nodes)


@dataclasses.dataclass(frozen=True)
class Candidate:
    name: str
    parameter: str
    reference: float              # parameter value at s = 1 (SI)
    fixed: tuple = ()             # other parameters of the effect, (name, SI value)
    bounds: tuple = (0.0, 3.0)    # allowed strengths
    log: bool = False             # value = reference ** s (s = 0 -> 1) instead of s * reference
    description: str = ""
    holds: tuple = ()             # baseline parameters divided by the value, so that their
    #                               product with it (a combination the data pin) stays put
    shape: Shape | None = None    # the family's shape parameter (None: the effect has none)
    #: True for a systematic error of the stated specimen (its geometry), which competes
    #: with the physical effects for the data but is not missing physics (``NUISANCES``)
    nuisance: bool = False

    def values(self, s: float, shape: float | None = None) -> dict:
        """The FOM parameters of the effect at strength s and shape value ``shape`` (SI;
        None: the reference's, from ``fixed``)."""
        v = self.reference ** s if self.log else s * self.reference
        out = {self.parameter: float(v), **dict(self.fixed)}
        if shape is not None:
            if self.shape is None:
                raise InputError("shape", f"{self.name} has no shape parameter")
            out[self.shape.parameter] = float(shape)
        return out

    def apply(self, base: dict, s: float, shape: float | None = None) -> dict:
        """The baseline ``base`` (SI values; missing ones at their defaults) with the effect
        switched on at strength s (and shape value ``shape``)."""
        out = dict(base) | self.values(s, shape)
        v = out[self.parameter]
        for name in self.holds:
            out[name] = value_of(base, name) / v
        return out


#: nuisance factors on the stated specimen geometry (1: as stated), with the relative bound
#: of their refit: a systematic error of the measured ZP thickness and diameter, which a
#: baseline may absorb instead of reading it as missing physics (``Settings.free``)
GEOMETRY_SCALES = {"t_zp_scale": 0.2, "D_scale": 0.06}


def value_of(values: dict, name: str) -> float:
    """values[name], or the parameter's default (SI; a geometry scale: 1) where it is not given."""
    if name in values:
        return float(values[name])
    if name in GEOMETRY_SCALES:
        return 1.0
    return float(Parameters()[name])


# shape ranges: 0.2-10x the reference's time and energy scales; the friction's slip length
# from nearly Coulomb (20 nm) to a micrometre (about a tenth of the plates' lateral slip)
LIBRARY = (
    Candidate("ooplasm viscoelasticity", "op_visc_modulus", 300.0, (("op_visc_time", 5.0),),
              description="Maxwell branch on the ooplasm's isochoric response",
              shape=Shape("op_visc_time", 1.0, 50.0, 3)),
    Candidate("zona damage", "damage_max", 0.3, (("damage_energy", 300.0),), (0.0, 3.0),
              description="Mullins-type softening of the zona matrix", shape=Shape("damage_energy", 60.0, 3000.0, 3)),
    Candidate("contact friction", "mu_f", 0.3, description="regularised Coulomb friction at plates and sphere",
              shape=Shape("slip_reg", 2e-8, 1e-6, 2)),
    # reference: in-plane flow, along the ZP's tangential filaments, 10x easier than
    # through the thickness (fibrous media conduct more easily along their fibres); s < 0
    # reverses it. The FOM's k_ref is the in-plane value (k_ratio = through / in-plane), so
    # k_ref is divided by k_ratio: the through-thickness conductivity, which the drainage
    # of a thin shell and hence the calibration pin, stays the baseline's.
    Candidate("anisotropic permeability", "k_ratio", 0.1, (), (-2.0, 2.0), True,
              description="in-plane conductivity raised over the through-thickness one", holds=("k_ref",)),
)


#: the stated geometry's errors as candidates beside the physical ones: a ZP thickness or
#: diameter off from the measured one changes the drainage and the contact as some effects
#: do, so the naming weighs them with the same evidence; the strength s scales the stated
#: value by reference ** s (s = 0: as stated; |s| <= 1: within the bounds of GEOMETRY_SCALES)
NUISANCES = (
    Candidate("ZP thickness error", "t_zp_scale", 1.0 + GEOMETRY_SCALES["t_zp_scale"], (), (-1.0, 1.0), True,
              description="the ZP thickness differs from the stated one (a measurement error, not physics)",
              nuisance=True),
    Candidate("diameter error", "D_scale", 1.0 + GEOMETRY_SCALES["D_scale"], (), (-1.0, 1.0), True,
              description="the diameter differs from the stated one (a measurement error, not physics)",
              nuisance=True),
)


def by_name(name: str) -> Candidate:
    for c in LIBRARY + NUISANCES:
        if c.name == name or c.parameter == name:
            return c
    raise InputError("candidate", f"unknown effect {name!r}; the library has "
                     f"{', '.join(c.name for c in LIBRARY + NUISANCES)}")
