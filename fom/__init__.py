"""oomech.fom — the full-order model: material laws at quadrature points, parameters,
and (issue 3) the axisymmetric biphasic finite-element model.

Modules: ``parameters`` (Table 1, validated), ``units`` (solver unit system),
``fibres`` (Eq. 5-6), ``zona`` (Eq. 8-12), ``barrier`` (U(J)), ``permeability``
(Eq. 14), ``ooplasm`` (Eq. 15, mixed split), ``strip`` (Sec. 5.4 benchmark).
"""

#: revision of the FOM's answer: raised when a change of the code or of a default changes
#: the curves of a campaign spec (one without a [solver] table, say). Campaign folders
#: record it; a folder made by another revision is refused instead of mixed with it.
#: 2: the FE Newton tolerance 1e-9 -> 1e-6 (oomech.tolerances.newton_rtol): the curves move
#: by about 1e-6 of peak force at fixed steps, but the adaptive control can take other steps
#: (126 -> 121 on the coarse accurate compression relaxation)
#: 3: converged defaults (issue 45): the implicit fibre update in 2 sub-steps along the step's
#: stretch path, ramp steps of delta 0.005, the local-error control on (0.5 uN, 5e-4), the
#: graded mesh (``simulate``; a campaign spec names its mesh); solver_table.FAST is the old
#: 4: the converged defaults of 2026-12-24 (issue 45): the "graded-layers" mesh (graded's
#: ZP layers doubled) and ramp steps of delta 0.0025; runs of revision 3 are reproduced
#: with its mesh (recorded) and solver_table.REVISION3
#: 5: the ramp cap doubled on slow moving segments (|d delta / dt| < 0.005 /s: the paper's
#: cyclic legs; Stepping.slow_rate, slow_factor), the fast ramps' cap unchanged; the local
#: force tolerance at most 2 % of the peak force (force_rtol) and the volume tolerance
#: 5e-4 -> 2.5e-4; runs of revision 4 are reproduced with solver_table.REVISION4
REVISION = 5
