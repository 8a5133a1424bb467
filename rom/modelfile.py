"""ROM files: plain arrays in a NumPy ``.npz`` plus a JSON header; loading never executes
code (``allow_pickle=False``) and checks the format, version and shapes."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from oomech import npzfile
from oomech.errors import InputError

FORMAT = "oomech-rom-podregression"
FORMAT_VERSION = 1


def save(model, path) -> Path:
    from oomech.rom.regression import FIELDS, header

    arrays = {"box_low": model.box.low, "box_high": model.box.high, "box_log": model.box.log.astype(np.int8),
              "U": model.U, "Y": model.Y, "points": model.points, "phase": model.phase, "breakpoints": model.breakpoints}
    for f in FIELDS:
        arrays[f"modes_{f}"] = model.bases[f].modes
        arrays[f"sv_{f}"] = model.bases[f].singular_values
    return npzfile.write(path, arrays, json.loads(header(model)) | {"format": FORMAT, "format_version": FORMAT_VERSION})


def load(path):
    from oomech.rom.pod import PODResult
    from oomech.rom.regression import FIELDS, PODRegression
    from oomech.surrogate.curves import InputBox

    path = Path(path)
    a, h = npzfile.read(path, "rom", FORMAT, FORMAT_VERSION, "ROM")
    try:
        need = ["box_low", "box_high", "box_log", "U", "Y", "points", "phase", "breakpoints"]
        need += [f"{x}_{f}" for f in FIELDS for x in ("modes", "sv")]
        npzfile.require(a, need, path, "rom")
        layout = {k: tuple(v) for k, v in h["layout"].items()}
        n_u, n_mu, n_p = h["n"]
        ns = a["points"].size
        problems = []
        if a["U"].shape != (a["Y"].shape[0], len(h["names"])):
            problems.append("training inputs do not match the features")
        if max(e for _, e in layout.values()) != a["Y"].shape[1]:
            problems.append("feature layout does not match the training features")
        for f, n in zip(FIELDS, (n_u, n_mu, n_p)):
            m = a[f"modes_{f}"]
            s, e = layout[f]
            if m.shape[1] != n or (e - s) != ns * m.shape[0]:
                problems.append(f"modes of {f} have shape {m.shape}, expected (k, {n}) with {(e - s) // max(ns, 1)} modes")
        if problems:
            raise InputError("rom", f"{path}: " + "; ".join(problems))
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError("rom", f"{path}: malformed ROM file ({type(exc).__name__}: {exc})") from None
    box = InputBox(tuple(h["names"]), a["box_low"].astype(float), a["box_high"].astype(float), a["box_log"].astype(bool))
    bases = {f: PODResult(a[f"modes_{f}"], a[f"sv_{f}"], float("nan")) for f in FIELDS}
    return PODRegression(h["tag"], box, bases, a["U"], a["Y"], layout, a["points"].astype(int), n_u, n_mu, n_p,
                         a["phase"], a["breakpoints"].astype(int), h["protocol"], h["meta"], h["kernel"])
