"""One interface for every model: ``simulate(case, protocol, params, model=...)``.

The full-order model, the POD reduced model and the neural surrogate answer the same
question and return the same Dataset schema (see :mod:`oomech.fom.simulate`), so
calibration, screening and reports never care which one they hold.
"""
from __future__ import annotations

MODELS = ("fom", "rom", "surrogate")


def simulate(case="compression", protocol="relaxation", params=None, model="fom", **options):
    from oomech.errors import InputError

    if model == "fom":
        from oomech.fom.simulate import simulate as fom_simulate
        return fom_simulate(case, protocol, params, **options)
    if model in MODELS:
        raise InputError("model", f"{model!r} is not available yet in this version; use 'fom'")
    raise InputError("model", f"must be one of {', '.join(MODELS)}, got {model!r}")
