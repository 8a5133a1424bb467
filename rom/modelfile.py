"""ROM files: plain arrays in a NumPy ``.npz`` plus a JSON header; loading never executes
code (``allow_pickle=False``) and checks the format, version and shapes."""
from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from oomech import npzfile
from oomech.errors import InputError
from oomech.fom.spaces import SAMPLING_UNITS
from oomech.rom.galerkin import GalerkinROM
from oomech.rom.pod import PODResult, captured_energy
from oomech.rom.regression import FIELDS, PODRegression, header
from oomech.surrogate.curves import InputBox

FORMAT = "oomech-rom-podregression"
FORMAT_VERSION = 1
GALERKIN_FORMAT = "oomech-rom-galerkin"
GALERKIN_VERSION = 1
#: the headers' keys and their JSON types (``?``: optional; older files lack them)
HEADER = {"kernel": str, "layout": dict, "meta": dict, "n": list, "names": list, "protocol": dict, "tag": str}
GALERKIN_HEADER = {"case": str, "level": str, "protocol": dict, "blocks": dict, "n_supremizers": int,
                   "names": list, "meta": dict, "sampling?": str}


def kind(path) -> str:
    """"galerkin" or "regression" from a ROM file's header (nothing else is read)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            h = json.loads(str(z["header"])) if "header" in z.files else {}
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, json.JSONDecodeError):
        return "regression"          # let load() report what is wrong
    return "galerkin" if isinstance(h, dict) and h.get("format") == GALERKIN_FORMAT else "regression"


def save_galerkin(rom, path) -> Path:
    arrays = {"V": rom.V, "box_low": rom.box.low, "box_high": rom.box.high, "box_log": rom.box.log.astype(np.int8)}
    if rom.hyper_reduced:
        arrays |= {"zp_rows": rom.zp_rows, "zp_weights": rom.zp_weights, "op_rows": rom.op_rows,
                   "op_weights": rom.op_weights}
    header = {"format": GALERKIN_FORMAT, "format_version": GALERKIN_VERSION, "case": rom.case, "level": rom.level,
              "protocol": rom.protocol, "blocks": rom.blocks, "n_supremizers": rom.n_supremizers,
              "names": list(rom.box.names), "meta": rom.meta, "sampling": rom.sampling}
    return npzfile.write(path, arrays, json.loads(json.dumps(header)))


def load_galerkin(path):
    path = Path(path)
    a, h = npzfile.read(path, "rom", GALERKIN_FORMAT, GALERKIN_VERSION, "ROM")
    npzfile.check_header(h, GALERKIN_HEADER, path, "rom")
    try:
        npzfile.require(a, ["V", "box_low", "box_high", "box_log"], path, "rom")
        blocks = {k: tuple(int(x) for x in v) for k, v in h["blocks"].items()}
        V = np.asarray(a["V"], dtype=float)
        if V.ndim != 2 or max(e for _, e in blocks.values()) != V.shape[1]:
            raise InputError("rom", f"{path}: basis of shape {V.shape} does not match its blocks {blocks}")
        if not np.all(np.isfinite(V)):
            raise InputError("rom", f"{path}: basis contains non-finite values")
        samp = {}
        if "zp_rows" in a:
            samp = {k: a[k] for k in ("zp_rows", "zp_weights", "op_rows", "op_weights")}
            if np.any(samp["zp_weights"] <= 0) or np.any(samp["op_weights"] <= 0):
                raise InputError("rom", f"{path}: ECSW weights must be positive")
            # files written before point sampling existed sampled elements
            samp["sampling"] = h.get("sampling", "element")
            if samp["sampling"] not in SAMPLING_UNITS:
                raise InputError("rom", f"{path}: sampling must be one of {list(SAMPLING_UNITS)}, "
                                        f"got {samp['sampling']!r}")
        box = InputBox(tuple(h["names"]), a["box_low"].astype(float), a["box_high"].astype(float),
                       a["box_log"].astype(bool))
        return GalerkinROM(h["case"], h["level"], h["protocol"], V, blocks, int(h["n_supremizers"]), box,
                           meta=h.get("meta", {}), **samp)
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError("rom", f"{path}: malformed ROM file ({type(exc).__name__}: {exc})") from None


def save(model, path) -> Path:
    arrays = {"box_low": model.box.low, "box_high": model.box.high, "box_log": model.box.log.astype(np.int8),
              "U": model.U, "Y": model.Y, "points": model.points, "phase": model.phase, "breakpoints": model.breakpoints}
    for f in FIELDS:
        arrays[f"modes_{f}"] = model.bases[f].modes
        arrays[f"sv_{f}"] = model.bases[f].singular_values
    return npzfile.write(path, arrays, json.loads(header(model)) | {"format": FORMAT, "format_version": FORMAT_VERSION})


def load(path):
    path = Path(path)
    a, h = npzfile.read(path, "rom", FORMAT, FORMAT_VERSION, "ROM")
    npzfile.check_header(h, HEADER, path, "rom")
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
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError("rom", f"{path}: malformed ROM file ({type(exc).__name__}: {exc})") from None
    box = InputBox(tuple(h["names"]), a["box_low"].astype(float), a["box_high"].astype(float), a["box_log"].astype(bool))
    bases = {f: PODResult(a[f"modes_{f}"], a[f"sv_{f}"], captured_energy(a[f"sv_{f}"], a[f"modes_{f}"].shape[0]))
             for f in FIELDS}
    return PODRegression(h["tag"], box, bases, a["U"], a["Y"], layout, a["points"].astype(int), n_u, n_mu, n_p,
                         a["phase"], a["breakpoints"].astype(int), h["protocol"], h["meta"], h["kernel"])
