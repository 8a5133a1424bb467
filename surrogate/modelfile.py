"""Surrogate model files: plain arrays in a NumPy ``.npz`` plus one JSON header.

Loading uses ``numpy.load(allow_pickle=False)`` and ``json``: no code in a file is ever
executed. The header names the format and its version; every array the model needs is
checked for presence and shape, and a foreign, truncated or corrupted file is refused
with a message that says what is wrong.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from oomech import npzfile
from oomech.errors import InputError
from oomech.surrogate import history, warp
from oomech.surrogate.curvepod import CurvePOD
from oomech.surrogate.curves import InputBox
from oomech.surrogate.model import Surrogate
from oomech.surrogate.network import Ensemble

FORMAT = "oomech-surrogate"
FORMAT_VERSION = 1
#: the header's keys and their JSON types (``?``: optional, files before it have none)
HEADER = {"names": list, "blocks": list, "layers": int, "tags": list, "protocols": dict, "fixed": dict,
          "meta": dict, "spread_scale?": dict, "warp?": dict}


def save(model, path) -> Path:
    arrays = {"box_low": model.box.low, "box_high": model.box.high, "box_log": model.box.log.astype(np.int8),
              "coef_scale": model.coef_scale}
    for b, pod in enumerate(model.pods):
        arrays[f"pod{b}_mean"] = pod.mean
        arrays[f"pod{b}_basis"] = pod.basis
        arrays[f"pod{b}_sv"] = pod.singular_values
        arrays[f"pod{b}_scale"] = np.array(pod.scale)
    for i, (W, bias) in enumerate(model.ensemble.layers):
        arrays[f"layer{i}_W"], arrays[f"layer{i}_b"] = W, bias
    tags = list(model.protocols)
    for j, tag in enumerate(tags):
        arrays[f"phase{j}"] = model.phase[tag]
        arrays[f"breakpoints{j}"] = model.breakpoints[tag]
    header = {"format": FORMAT, "format_version": FORMAT_VERSION, "names": list(model.box.names),
              "blocks": [list(k) for k in model.blocks], "layers": len(model.ensemble.layers), "tags": tags,
              "protocols": model.protocols, "fixed": model.fixed, "meta": model.meta,
              "spread_scale": model.spread_scale,
              "warp": {"knots": int(model.warp_knots), "quantities": list(model.warp_quantities),
                       "residual": list(model.residual_quantities), "smooth_modes": int(model.smooth_modes)}}
    return npzfile.write(path, arrays, header)


def load_any(path):
    """A fixed-protocol surrogate (:func:`load`) or a history surrogate
    (:func:`oomech.surrogate.history.load`), as the file's header says."""
    return history.load(path) if history.is_history_file(path) else load(path)


def load(path):
    """Read and validate a surrogate file; raises :class:`InputError` naming the problem."""
    path = Path(path)
    arrays, h = npzfile.read(path, "model", FORMAT, FORMAT_VERSION, "surrogate")
    npzfile.check_header(h, HEADER, path, "model")
    try:
        if not all(isinstance(n, str) for n in h["names"]) or not all(isinstance(t, str) for t in h["tags"]):
            raise InputError("model", f"{path}: malformed header: names and tags must be lists of strings")
        if sorted(h["protocols"]) != sorted(h["tags"]) or not all(
                isinstance(v, dict) and isinstance(v.get("case"), str) and isinstance(v.get("label"), str)
                for v in h["protocols"].values()):
            raise InputError("model", f"{path}: malformed header: protocols must give case and label for every tag")
        if not all(isinstance(k, str) and isinstance(v, (int, float)) and not isinstance(v, bool)
                   for k, v in h["fixed"].items()):
            raise InputError("model", f"{path}: malformed header: fixed must map names to numbers")
        d = len(h["names"])
        need = ["box_low", "box_high", "box_log", "coef_scale"]
        need += [f"pod{b}_{x}" for b in range(len(h["blocks"])) for x in ("mean", "basis", "sv", "scale")]
        need += [f"layer{i}_{x}" for i in range(h["layers"]) for x in ("W", "b")]
        need += [f"{x}{j}" for j in range(len(h["tags"])) for x in ("phase", "breakpoints")]
        npzfile.require(arrays, need, path, "model")
        box = InputBox(tuple(h["names"]), arrays["box_low"].astype(float), arrays["box_high"].astype(float),
                       arrays["box_log"].astype(bool))
        pods = tuple(CurvePOD(arrays[f"pod{b}_mean"], float(arrays[f"pod{b}_scale"]), arrays[f"pod{b}_basis"],
                              arrays[f"pod{b}_sv"]) for b in range(len(h["blocks"])))
        layers = tuple((arrays[f"layer{i}_W"], arrays[f"layer{i}_b"]) for i in range(h["layers"]))
        k = sum(p.modes for p in pods)
        wh = h.get("warp", {"knots": 0, "quantities": []})     # files before warps: none
        knots, wq = wh["knots"], tuple(wh["quantities"])
        rq, sm = tuple(wh.get("residual", ())), wh.get("smooth_modes", 0)      # files before residual warps: none
        if not (isinstance(knots, int) and not isinstance(knots, bool) and 0 <= knots <= 64) or \
                not all(isinstance(q, str) for q in wq + rq) or \
                not (isinstance(sm, int) and not isinstance(sm, bool) and 0 <= sm <= 1000):
            raise InputError("model", f"{path}: warp must hold knots in [0, 64], quantity names and "
                                      f"smooth_modes in [0, 1000], got {wh!r}")
        bps = {t: arrays[f"breakpoints{j}"] for j, t in enumerate(h["tags"])}
        blocks = tuple(tuple(b) for b in h["blocks"])
        wl = warp.layout(blocks, bps, wq + rq, knots, start=k)
        rl = warp.residual_layout(blocks, [p.modes for p in pods], rq, sm, knots, start=warp.n_outputs(k, wl))
        n_out = warp.n_outputs(k, wl, rl)
        problems = []
        if any(a.shape != (d,) for a in (box.low, box.high, box.log)):
            problems.append(f"box arrays must have shape ({d},)")
        if layers[0][0].shape[1] != d or layers[-1][0].shape[2] != n_out or arrays["coef_scale"].shape != (k,):
            problems.append(f"network maps {layers[0][0].shape[1]} -> {layers[-1][0].shape[2]}, expected {d} -> {n_out}")
        for a, b in zip(layers[:-1], layers[1:]):
            if a[0].shape[2] != b[0].shape[1] or a[1].shape != (a[0].shape[0], 1, a[0].shape[2]):
                problems.append("layer shapes do not chain")
                break
        for (tag, _), pod in zip(h["blocks"], pods):
            j = h["tags"].index(tag)
            if pod.mean.shape != arrays[f"phase{j}"].shape or pod.basis.shape[1] != pod.mean.size:
                problems.append(f"block {tag}: POD shapes do not match its grid")
        finite = all(np.all(np.isfinite(v)) for v in arrays.values() if v.dtype.kind == "f")
        if not finite:
            problems.append("non-finite numbers in the weights")
        if problems:
            raise InputError("model", f"{path}: " + "; ".join(problems))
        model = Surrogate(box, tuple(tuple(b) for b in h["blocks"]), pods, arrays["coef_scale"].astype(float),
                          Ensemble(layers), {t: arrays[f"phase{j}"] for j, t in enumerate(h["tags"])},
                          {t: arrays[f"breakpoints{j}"] for j, t in enumerate(h["tags"])}, h["protocols"], h["fixed"],
                          h["meta"], warp_knots=knots if wl else 0, warp_quantities=wq if wl else (),
                          residual_quantities=rq if rl else (), smooth_modes=sm if rl else 0)
    except (KeyError, TypeError, IndexError, AttributeError, ValueError) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError("model", f"{path}: malformed surrogate file ({type(exc).__name__}: {exc})") from None
    scales = h.get("spread_scale", {})          # files before it: the ensemble's own spread
    if not isinstance(scales, dict):
        raise InputError("model", f"{path}: spread_scale must be a table of quantity -> factor")
    try:
        return model.with_spread_scale(scales)
    except InputError as exc:
        raise InputError("model", f"{path}: {exc}") from None
