"""Acquisition scores: where new FOM samples would teach the surrogate most.

Two scores of a parameter set:

* :func:`spread_score`, the largest reported ensemble spread of one output quantity over
  every protocol's curve (in the quantity's units). On the reference campaign it ranks
  the held-out samples by their largest ZP volume error with Spearman 0.70
  (``benchmarks/surrogate_error_map.py``), although it underestimates the error at the
  kinks themselves, and its largest values lie on the box's faces.
* :func:`fit_error_model`, a smooth model of the surrogate's own error: a Gaussian
  process (anisotropic Matérn-5/2 plus noise) of the logarithm of each training sample's
  largest error, fitted to the training split only (no held-out sample is used). On the
  reference campaign the training errors grow with the dissipative-to-elastic fibre
  stiffness ratio c_fd / c_f as the held-out ones do (Spearman 0.62 and 0.49).
"""
from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from oomech.datasets import enrich, sampling
from oomech.errors import InputError
from oomech.surrogate import metrics


def spread_score(model, X, quantity: str = "volume_zp", batch: int = 4096) -> np.ndarray:
    """(n,) largest spread of ``quantity`` over its blocks' points for the rows of ``X``
    (physical inputs in the model's input order); inputs outside the box are refused."""
    quantities = sorted({q for _, q in model.blocks})
    if quantity not in quantities:
        raise InputError("quantity", f"must be one of {', '.join(quantities)}, got {quantity!r}")
    if model.ensemble.members < 2:
        raise InputError("surrogate", "an ensemble of at least 2 members is needed for a spread")
    X = np.atleast_2d(np.asarray(X, float))
    out = np.empty(X.shape[0])
    for a in range(0, X.shape[0], batch):
        p = model.predict(X[a:a + batch], spread=True, check=True, precision="float64")
        out[a:a + batch] = np.max([p[k + ("std",)].max(axis=1) for k in model.blocks if k[1] == quantity], axis=0)
    return out


@dataclasses.dataclass(frozen=True)
class ErrorModel:
    """Predicted largest error of ``quantity`` (its metric's units: pp for volumes) at
    physical inputs, from the errors of the samples it was fitted to."""
    gp: object
    box: object
    quantity: str
    errors: np.ndarray            # (n,) the fitted samples' errors

    def __call__(self, X) -> np.ndarray:
        U = self.box.to_unit(np.atleast_2d(np.asarray(X, float)))
        return np.exp(self.gp.predict(U))


def fit_error_model(model, cs, quantity: str = "volume_zp", seed: int = 0) -> ErrorModel:
    """:class:`ErrorModel` of ``model``'s ensemble-mean errors on the training samples of
    ``cs`` (a CurveSet of the campaign it learned; held-out samples are left out)."""
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

    if quantity not in {q for _, q in model.blocks}:
        raise InputError("quantity", f"must be one of {', '.join(sorted({q for _, q in model.blocks}))}, got {quantity!r}")
    tr = cs.where("train")
    if tr.n < 8:
        raise InputError("campaign", f"needs at least 8 usable training samples for an error model, has {tr.n}")
    pred = model.predict(tr.X, spread=False, check=True, precision="float64")
    e = metrics.sample_max_errors(pred, tr.blocks, quantity)
    floor = max(1e-12, 1e-3 * float(np.median(e)))
    d = tr.X.shape[1]
    kern = ConstantKernel(1.0, (1e-3, 1e3)) * Matern(np.ones(d), (1e-2, 1e3), nu=2.5) + WhiteKernel(0.1, (1e-6, 1e1))
    gp = GaussianProcessRegressor(kern, normalize_y=True, n_restarts_optimizer=2, random_state=seed)
    with warnings.catch_warnings():          # length scales at a bound are expected for flat directions
        warnings.simplefilter("ignore", ConvergenceWarning)
        gp.fit(model.box.to_unit(tr.X), np.log(np.maximum(e, floor)))
    return ErrorModel(gp, model.box, quantity, e)


@dataclasses.dataclass(frozen=True)
class Proposal:
    """New samples for a campaign: the enrichment spec, the picks and how they were scored."""

    spec: object                # datasets.spec.CampaignSpec of the picks (listed design, all training)
    selection: object           # datasets.enrich.Selection (indices into the candidates, their scores)
    candidate_scores: np.ndarray
    what: str                   # the score, in words


def check_model_box(spec, model) -> None:
    """A surrogate can score candidates of a campaign only if it learned the same box."""
    names = tuple(r.name for r in spec.vary)
    if tuple(model.box.names) != names or not (
            np.allclose(model.box.low, [r.low for r in spec.vary], rtol=1e-12, atol=0)
            and np.allclose(model.box.high, [r.high for r in spec.vary], rtol=1e-12, atol=0)):
        raise InputError("surrogate", f"its box ({', '.join(model.box.names)}) is not the spec's [vary] box")


def propose(spec, model, samples: int, acquisition: str = "spread", quantity: str = "volume_zp",
            candidates: int = 8192, min_distance: float = 0.2, power: float = 2.0, seed: int = 1,
            curves=None, name: str | None = None) -> Proposal:
    """``samples`` new points of ``spec``'s box where ``model`` (trained on it) would learn
    most: greedily by its ensemble spread (``acquisition="spread"``), or drawn with a density
    following its error predicted from the training samples' errors (``"error"``; needs the
    base campaign's ``curves``, :func:`oomech.surrogate.curves.from_campaign`), at least
    ``min_distance`` apart and from the campaign's own samples (unit cube)."""
    check_model_box(spec, model)
    if acquisition not in ("spread", "error"):
        raise InputError("acquisition", f"must be spread or error, got {acquisition!r}")
    if not (np.isfinite(power) and 0.0 < power <= 10.0):
        raise InputError("power", f"allowed range is (0, 10], got {power}")
    names = tuple(r.name for r in spec.vary)
    X = enrich.candidates(spec, candidates, seed)
    have = sampling.design(spec)
    existing = enrich.to_unit(spec, np.stack([have[n] for n in names], axis=1)) if names else None
    U = enrich.to_unit(spec, X)
    if acquisition == "spread":
        score = spread_score(model, X, quantity)
        sel = enrich.select(U, score, samples, min_distance, existing)
        what = f"spread of {quantity}"
    else:
        if curves is None:
            raise InputError("campaign", "the error acquisition needs the base campaign's curves (campaign.nc)")
        if curves.spec_hash != model.meta.get("dataset_hash"):
            raise InputError("campaign", f"is campaign {curves.spec_hash}, the surrogate learned {model.meta.get('dataset_hash')}")
        em = fit_error_model(model, curves, quantity, seed=seed)
        score = em(X)
        sel = enrich.thin(U, score ** power, samples, min_distance, existing, seed=seed)
        sel = enrich.Selection(sel.index, score[sel.index], sel.skipped_close)
        what = f"predicted {quantity} error (fitted to {em.errors.size} training samples, density ~ error^{power:g})"
    return Proposal(enrich.enriched_spec(spec, X[sel.index], name), sel, score, what)
