"""One interface for every model: ``simulate(case, protocol, params, model=...)``.

The full-order model, the POD reduced model and the neural surrogate answer the same
question and return the same Dataset schema (:mod:`oomech.schema`), so
calibration, screening and reports never care which one they hold.
"""
from __future__ import annotations

from oomech.errors import InputError
from oomech.fom.simulate import simulate as fom_simulate
from oomech.rom import galerkin, modelfile, regression
from oomech.surrogate import history
from oomech.surrogate import modelfile as surrogate_file
from oomech.surrogate.model import Surrogate

MODELS = ("fom", "rom", "surrogate", "history")


def simulate(case="compression", protocol="relaxation", params=None, model="fom", **options):
    if model == "fom":
        return fom_simulate(case, protocol, params, **options)
    if model == "rom":
        which = options.pop("rom", None)
        if which is None:
            raise InputError("rom", "model='rom' needs rom=PATH (a file from 'oomech rom build') or a loaded ROM")
        if isinstance(which, (str, bytes)) or hasattr(which, "__fspath__"):
            which = modelfile.load_galerkin(which) if modelfile.kind(which) == "galerkin" else modelfile.load(which)
        if isinstance(which, galerkin.GalerkinROM):
            return galerkin.simulate(which, case, protocol, _values(params), **options)
        return regression.to_dataset(which, case, protocol, _values(params), **options)
    if model == "surrogate":
        return _surrogate(options.pop("surrogate", None), options).to_dataset(case, protocol, _values(params), **options)
    if model == "history":
        which = options.pop("history", None)
        if which is None:
            raise InputError("history", "model='history' needs history=PATH (a history-surrogate file) or a "
                                        "loaded model")
        m = which if isinstance(which, history.HistoryModel) else history.load(which)
        return m.to_dataset(case, protocol, _values(params), **options)
    raise InputError("model", f"must be one of {', '.join(MODELS)}, got {model!r}")


def _surrogate(which, options):
    if which is None:
        raise InputError("surrogate", "model='surrogate' needs surrogate=PATH (a file from 'oomech surrogate train') or a loaded model")
    m = which if isinstance(which, Surrogate) else surrogate_file.load(which)
    if "out_of_box" in options:
        m = m.with_out_of_box(options.pop("out_of_box"))
    return m


def _values(params):
    if params is None:
        return {}
    if hasattr(params, "as_dict"):
        return params.as_dict()
    return dict(params)
