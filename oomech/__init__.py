"""oomech: reduced-order and surrogate modelling of oocyte mechanics.

Data path: ``oomech.fom`` (full finite-element model and material laws) ->
``oomech.datasets`` -> ``oomech.rom`` / ``oomech.surrogate`` -> calibration and
discrepancy -> ``oomech.reports``.
"""
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

try:
    __version__ = _version("oomech")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
