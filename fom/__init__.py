"""oomech.fom — the full-order model: material laws at quadrature points, parameters,
and (issue 3) the axisymmetric biphasic finite-element model.

Modules: ``parameters`` (Table 1, validated), ``units`` (solver unit system),
``fibres`` (Eq. 5-6), ``zona`` (Eq. 8-12), ``barrier`` (U(J)), ``permeability``
(Eq. 14), ``ooplasm`` (Eq. 15, mixed split), ``strip`` (Sec. 5.4 benchmark).
"""
