"""The library of candidate physical effects (MODEL.md §8: the authors' own candidates plus
contact friction and permeability anisotropy). Each is an optional FOM extension whose
zero setting is the paper's model; its strength s maps to the FOM parameter it switches
on (s = 1 is a moderate reference strength)."""
from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class Candidate:
    name: str
    parameter: str
    reference: float              # parameter value at s = 1 (SI)
    fixed: tuple = ()             # other parameters of the effect, (name, SI value)
    bounds: tuple = (0.0, 3.0)    # allowed strengths
    log: bool = False             # value = reference ** s (s = 0 -> 1) instead of s * reference
    description: str = ""

    def values(self, s: float) -> dict:
        v = self.reference ** s if self.log else s * self.reference
        return {self.parameter: float(v), **dict(self.fixed)}


LIBRARY = (
    Candidate("ooplasm viscoelasticity", "op_visc_modulus", 300.0, (("op_visc_time", 5.0),),
              description="Maxwell branch on the ooplasm's isochoric response"),
    Candidate("zona damage", "damage_max", 0.3, (("damage_energy", 300.0),), (0.0, 3.0),
              description="Mullins-type softening of the zona matrix"),
    Candidate("contact friction", "mu_f", 0.3, description="regularised Coulomb friction at plates and sphere"),
    # reference: through-thickness flow 10x harder than in-plane, along the ZP's tangential
    # filaments (fibrous media conduct more easily along their fibres); s < 0 reverses it.
    # At 1/3 the peak force of a short compression relaxation moves by 0.37 uN, at 1/10 by
    # 1.4 uN, comparable to the other references (ooplasm Maxwell branch: 1.8 uN).
    Candidate("anisotropic permeability", "k_ratio", 0.1, (), (-2.0, 2.0), True,
              description="through-thickness / in-plane hydraulic conductivity"),
)


def by_name(name: str) -> Candidate:
    from oomech.errors import InputError
    for c in LIBRARY:
        if c.name == name or c.parameter == name:
            return c
    raise InputError("candidate", f"unknown effect {name!r}; the library has {', '.join(c.name for c in LIBRARY)}")
