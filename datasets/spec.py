"""Campaign specification: what to vary, how to sample, which load cases and protocols.

A TOML file, validated on load (every error names the key and what is allowed)::

    [campaign]
    name = "reference"
    samples = 64
    sampler = "sobol"          # or "lhs" (scipy.stats.qmc), seeded, or "listed" ([design])
    seed = 1
    mesh = "coarse"
    cases = ["compression", "indentation"]
    protocols = ["relaxation", "cyclic"]     # names, files, or tables (below)
    split = [0.8, 0.1, 0.1]   # train / validation / test, by sample, seeded
    output_rate = 1.0         # points per second on moving segments (protocol-aligned grid)
    min_points = 16           # at least this many intervals per moving segment
    hold_points = 60          # intervals per hold, graded geometrically from its start
    hold_first = 0.05         # s, first interval of a hold
    fields_samples = 0        # the first N samples also store the unknown vector [u, mu, p]
    fields_snapshots = 21     # at this many equally spaced times (separate file, for POD)

    [vary.c0]                  # any Table 1 parameter, or D / t_zp (geometry, um)
    low = 8e3
    high = 3e4
    scale = "log"              # or "linear"

    [fixed]                    # other parameters (SI)
    N = 32

    [[protocol]]               # optional extra protocols as tables
    kind = "relaxation"        # relaxation: rate (um/s), delta, hold (s); cyclic: rate, delta, cycles
    rate = 5.25
    delta = 0.3
    hold = 20.0

    [solver]                   # optional overrides of oomech.tolerances and of Stepping
    newton_maxiter = 25        # (SOLVER_RANGES lists the keys and their ranges)
    viscous_substeps = 8

    [design]                   # sampler = "listed" only: every varied quantity's values,
    c0 = [1.2e4, 2.5e4]        # one per sample, inside its [vary] range (oomech dataset enrich)

:func:`dumps` writes a spec back as TOML that :func:`parse` reads to the same spec.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path

import numpy as np
import tomllib

from oomech.datasets import grid
from oomech.errors import InputError
from oomech.fom import protocol as P
from oomech.fom.histories import HistoryClass
from oomech.fom.mesh import DEFAULT_LEVEL, LEVELS, Geometry
from oomech.fom.parameters import SPECS, Parameters
from oomech.fom.solver_table import solver_settings

GEOMETRY = {"D": (10.0, 1000.0), "t_zp": (0.1, 100.0)}
SAMPLERS = ("sobol", "lhs", "listed")
CASES = ("compression", "indentation")


@dataclasses.dataclass(frozen=True)
class Range:
    name: str
    low: float
    high: float
    scale: str = "linear"


@dataclasses.dataclass(frozen=True)
class ProtocolSpec:
    kind: str                 # relaxation | cyclic | file
    options: tuple = ()       # sorted (key, value) pairs

    @property
    def label(self) -> str:
        if self.kind == "file":
            return Path(dict(self.options)["path"]).stem
        if self.kind == "history":
            return "history"
        if not self.options:
            return self.kind
        return self.kind + "_" + "_".join(f"{k}{v:g}" for k, v in self.options)

    @property
    def per_sample(self) -> bool:
        """Whether each sample has a protocol of its own (a drawn history)."""
        return self.kind == "history"

    def history_class(self) -> HistoryClass:
        return HistoryClass(**{k: v for k, v in self.options if k != "seed"})

    def build(self, D: float, sample: int | None = None):
        """The protocol for diameter ``D``; a history protocol is sample ``sample``'s own
        draw (seeded by the spec's history seed and the sample index, so a grown campaign
        keeps its earlier samples' histories)."""
        o = dict(self.options)
        if self.kind == "history":
            if sample is None:
                raise ValueError("a history protocol is drawn per sample: give the sample index")
            return self.history_class().draw(np.random.default_rng([int(o["seed"]), int(sample)]), D)
        if self.kind == "relaxation":
            return P.relaxation(D, **o)
        if self.kind == "cyclic":
            return P.cyclic(D, **o)
        if "sha256" in o and _digest(Path(o["path"])) != o["sha256"]:
            raise InputError("protocol", f"{o['path']} changed since the campaign spec was read (its identity "
                                         f"covers the file's contents): reload the spec, into a new folder")
        return P.from_file(o["path"])


@dataclasses.dataclass(frozen=True)
class CampaignSpec:
    name: str
    samples: int
    sampler: str
    seed: int
    mesh: str
    cases: tuple
    protocols: tuple          # ProtocolSpec
    vary: tuple               # Range
    fixed: tuple              # (name, value)
    split: tuple = (0.8, 0.1, 0.1)
    solver: tuple = ()
    output_rate: float = 1.0      # points per second on moving segments (see datasets.grid)
    fields_samples: int = 0       # the first samples also keep field snapshots (for POD)
    fields_snapshots: int = 21    # equally spaced snapshot times over each protocol
    min_points: int = 16
    hold_points: int = 60
    hold_first: float = 0.05
    #: earlier sample counts of a grown campaign (``[campaign] grown_from``): each block of
    #: samples between them is split on its own, so growing keeps the earlier labels
    grown_from: tuple = ()
    #: ``[steps]``: empty, the FOM's adaptive step control; else the FOM steps on a grid
    #: built like the output grid (same keys: rate, min_points, hold_points, hold_first;
    #: a key left out takes the output grid's value), fixed relative to the protocol. The
    #: adaptive control's step sequence depends on the parameters (Newton counts, local-
    #: error estimates), so its curves jitter by part of the time-discretisation error from
    #: one sample to the next (benchmarks/step_jitter.json); on a fixed grid they are smooth
    #: in the parameters, which is what a surrogate learns. The [solver] table still applies
    #: (sub-steps, Newton); its local-error tolerances then serve only runs off the grid
    #: (``simulate`` with the table, e.g. verifying a calibration on the FOM)
    steps: tuple = ()
    #: ``sampler = "listed"``: the samples' values, ((name, (value, ...)), ...) in [vary] order
    design: tuple = ()

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        for key in ("grown_from", "steps", "design"):
            if not d[key]:
                del d[key]               # specs without them keep their hash
        return json.loads(json.dumps(d))

    @property
    def hash(self) -> str:
        return hashlib.sha256(json.dumps(self.as_dict(), sort_keys=True).encode()).hexdigest()[:16]

    @property
    def reference_D(self) -> float:
        """Diameter whose protocol durations fix the point counts of the output grid."""
        fixed = dict(self.fixed)
        if "D" in fixed:
            return fixed["D"]
        for r in self.vary:
            if r.name == "D":
                return math.sqrt(r.low * r.high) if r.scale == "log" else 0.5 * (r.low + r.high)
        return Geometry().D

    def grid_nodes(self, ps: "ProtocolSpec", sample: int | None = None):
        """The output grid's points per segment (fractions; ``sample``: for a history)."""
        return grid.unit_nodes(ps.build(self.reference_D, sample), self.grid_rule())

    def grid_rule(self, **override):
        """The output grid's rule, with ``override`` (e.g. a [steps] table) replacing keys."""
        return grid.GridRule(**({"rate": self.output_rate, "min_points": self.min_points,
                                 "hold_points": self.hold_points, "hold_first": self.hold_first} | override))

    def step_times(self, ps: "ProtocolSpec", protocol, sample: int | None = None):
        """The FOM's step times on ``protocol`` (built from ``ps`` for one specimen) under
        ``[steps]``, or None for the adaptive step control."""
        if not self.steps:
            return None
        return grid.times(protocol, grid.unit_nodes(ps.build(self.reference_D, sample),
                                                    self.grid_rule(**dict(self.steps))))


def _require(table, key, kind, where):
    if key not in table:
        raise InputError(f"{where}.{key}", "is required")
    v = table[key]
    if kind is int and (not isinstance(v, int) or isinstance(v, bool)):
        raise InputError(f"{where}.{key}", f"must be an integer, got {v!r}")
    if kind is str and not isinstance(v, str):
        raise InputError(f"{where}.{key}", f"must be a string, got {v!r}")
    return v


def label_of(stored: dict) -> str:
    """The label of a protocol as a spec stores it (``as_dict``: kind and options)."""
    return ProtocolSpec(stored["kind"], tuple(tuple(o) for o in stored["options"])).label


def _digest(path: Path) -> str:
    """SHA-256 of a protocol file's bytes: the spec's identity covers its contents."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _protocol(entry, where) -> ProtocolSpec:
    if isinstance(entry, str):
        if entry in ("relaxation", "cyclic"):
            return ProtocolSpec(entry)
        if not Path(entry).is_file():
            raise InputError(where, f"must be 'relaxation', 'cyclic', a table or an existing file, got {entry!r}")
        path = Path(entry).resolve()
        return ProtocolSpec("file", (("path", str(path)), ("sha256", _digest(path))))
    if not isinstance(entry, dict):
        raise InputError(where, f"must be a name or a table, got {entry!r}")
    kind = entry.get("kind")
    if kind == "history":
        return _history(entry, where)
    allowed = {"relaxation": {"rate", "delta", "hold"}, "cyclic": {"rate", "delta", "cycles"}}
    if kind not in allowed:
        raise InputError(f"{where}.kind", f"must be 'relaxation', 'cyclic' or 'history', got {kind!r}")
    extra = set(entry) - allowed[kind] - {"kind"}
    if extra:
        raise InputError(f"{where}.{sorted(extra)[0]}", f"unknown option; allowed: {', '.join(sorted(allowed[kind]))}")
    opts = tuple(sorted((k, float(v) if k != "cycles" else int(v)) for k, v in entry.items() if k != "kind"))
    ps = ProtocolSpec(kind, opts)
    ps.build(142.71)                # validates rates and ranges now
    return ps


def _history(entry, where) -> ProtocolSpec:
    """A ``kind = "history"`` protocol table: the class (fom.histories.HistoryClass's
    fields, its defaults where left out) and the draws' seed; every option is stored, so
    the spec's identity covers the class."""
    fields = {f.name: f for f in dataclasses.fields(HistoryClass)}
    extra = set(entry) - set(fields) - {"kind", "seed"}
    if extra:
        raise InputError(f"{where}.{sorted(extra)[0]}", f"unknown option; allowed: {', '.join(sorted(fields))}, seed")
    opts = {}
    for k, v in entry.items():
        if k == "kind":
            continue
        want = bool if k == "unloading" else int if k in ("ramps_max", "seed") else float
        if want is bool and not isinstance(v, bool) or want is int and (isinstance(v, bool) or not isinstance(v, int)) \
                or want is float and (isinstance(v, bool) or not isinstance(v, (int, float))):
            raise InputError(f"{where}.{k}", f"must be {'true or false' if want is bool else want.__name__ + ' number'}, "
                                             f"got {v!r}")
        opts[k] = want(v)
    if opts.get("seed", 0) < 0:
        raise InputError(f"{where}.seed", f"must be an integer >= 0, got {opts['seed']!r}")
    try:
        cls = HistoryClass(**{k: v for k, v in opts.items() if k != "seed"})
    except InputError as exc:
        raise InputError(f"{where}.{exc.field.removeprefix('histories.')}", exc.message) from None
    full = dataclasses.asdict(cls) | {"seed": opts.get("seed", -1)}       # -1: the campaign's seed
    return ProtocolSpec("history", tuple(sorted(full.items())))


def parse(data: dict, base_dir: Path | None = None) -> CampaignSpec:
    unknown = set(data) - {"campaign", "vary", "fixed", "protocol", "solver", "steps", "design"}
    if unknown:
        raise InputError(sorted(unknown)[0], "unknown table; allowed: campaign, vary, fixed, protocol, solver, steps, "
                                             "design")
    c = data.get("campaign")
    if not isinstance(c, dict):
        raise InputError("campaign", "the [campaign] table is required")
    known = {"name", "samples", "sampler", "seed", "mesh", "cases", "protocols", "split", "output_rate",
             "fields_samples", "fields_snapshots", "min_points", "hold_points", "hold_first", "grown_from"}
    extra = set(c) - known
    if extra:
        raise InputError(f"campaign.{sorted(extra)[0]}", f"unknown key; allowed: {', '.join(sorted(known))}")
    name = _require(c, "name", str, "campaign")
    samples = _require(c, "samples", int, "campaign")
    if not 1 <= samples <= 1_000_000:
        raise InputError("campaign.samples", f"allowed range is [1, 1000000], got {samples}")
    sampler = c.get("sampler", "sobol")
    if sampler not in SAMPLERS:
        raise InputError("campaign.sampler", f"must be one of {', '.join(SAMPLERS)}, got {sampler!r}")
    seed = c.get("seed", 0)
    if not isinstance(seed, int) or seed < 0:
        raise InputError("campaign.seed", f"must be an integer >= 0, got {seed!r}")
    mesh = c.get("mesh", DEFAULT_LEVEL)
    if mesh not in LEVELS:
        raise InputError("campaign.mesh", f"must be one of {', '.join(LEVELS)}, got {mesh!r}")
    cases = tuple(c.get("cases", ["compression"]))
    for cs in cases:
        if cs not in CASES:
            raise InputError("campaign.cases", f"entries must be one of {', '.join(CASES)}, got {cs!r}")
    prots = [_protocol(p if not (isinstance(p, str) and base_dir and (base_dir / p).is_file()) else str(base_dir / p),
                       f"campaign.protocols[{i}]") for i, p in enumerate(c.get("protocols", ["relaxation"]))]
    prots += [_protocol(p, f"protocol[{i}]") for i, p in enumerate(data.get("protocol", []))]
    if not prots:
        raise InputError("campaign.protocols", "at least one protocol is required")
    if c.get("fields_samples", 0) and any(p.per_sample for p in prots):
        raise InputError("campaign.fields_samples", f"must be 0 with a history protocol (each sample's own grid; "
                                                    f"field snapshots are for fixed protocols), got "
                                                    f"{c['fields_samples']!r}")
    prots = [dataclasses.replace(p, options=tuple((k, seed if k == "seed" and v == -1 else v) for k, v in p.options))
             if p.kind == "history" else p for p in prots]
    labels = [p.label for p in prots]
    if len(set(labels)) != len(labels):
        raise InputError("campaign.protocols", f"duplicate protocols: {labels}")
    output_rate = c.get("output_rate", 1.0)
    if isinstance(output_rate, bool) or not isinstance(output_rate, (int, float)) or not 0.0 < output_rate <= 100.0:
        raise InputError("campaign.output_rate", f"allowed range is (0, 100] points per second, got {output_rate!r}")
    grid_keys = ("min_points", "hold_points", "hold_first")
    grid_ints = _checked_grid_table({k: c[k] for k in grid_keys if k in c}, "campaign", keys=grid_keys)
    hold_first = grid_ints.pop("hold_first", 0.05)
    grid_ints = {"min_points": 16, "hold_points": 60} | grid_ints
    fields_samples = c.get("fields_samples", 0)
    if not isinstance(fields_samples, int) or not 0 <= fields_samples <= samples:
        raise InputError("campaign.fields_samples", f"must be an integer in [0, samples = {samples}], got {fields_samples!r}")
    fields_snapshots = c.get("fields_snapshots", 21)
    if not isinstance(fields_snapshots, int) or not 2 <= fields_snapshots <= 10000:
        raise InputError("campaign.fields_snapshots", f"must be an integer in [2, 10000], got {fields_snapshots!r}")
    split = tuple(float(x) for x in c.get("split", (0.8, 0.1, 0.1)))
    if len(split) != 3 or any(x < 0 for x in split) or not math.isclose(sum(split), 1.0):
        raise InputError("campaign.split", f"must be three fractions >= 0 summing to 1, got {list(split)}")
    vary = []
    for pname, tab in (data.get("vary") or {}).items():
        where = f"vary.{pname}"
        if pname not in SPECS and pname not in GEOMETRY:
            raise InputError(where, "unknown parameter; vary a Table 1 name or D / t_zp")
        if not isinstance(tab, dict) or "low" not in tab or "high" not in tab:
            raise InputError(where, "needs low and high")
        extra = set(tab) - {"low", "high", "scale"}
        if extra:
            raise InputError(f"{where}.{sorted(extra)[0]}", "unknown key; allowed: low, high, scale")
        lo, hi = float(tab["low"]), float(tab["high"])
        scale = tab.get("scale", "linear")
        if scale not in ("linear", "log"):
            raise InputError(f"{where}.scale", f"must be 'linear' or 'log', got {scale!r}")
        if not lo < hi:
            raise InputError(where, f"needs low < high, got [{lo:g}, {hi:g}]")
        if scale == "log" and lo <= 0:
            raise InputError(f"{where}.low", f"must be > 0 on a log scale, got {lo:g}")
        if pname in SPECS:
            if SPECS[pname].integer:
                raise InputError(where, "integer parameters cannot be sampled; put them in [fixed]")
            for v, side in ((lo, "low"), (hi, "high")):
                try:
                    SPECS[pname].check(v)
                except InputError as exc:
                    raise InputError(f"{where}.{side}", exc.message) from None
        else:
            gl, gh = GEOMETRY[pname]
            if lo < gl or hi > gh:
                raise InputError(where, f"allowed range is [{gl:g}, {gh:g}] um, got [{lo:g}, {hi:g}]")
        vary.append(Range(pname, lo, hi, scale))
    fixed = dict(data.get("fixed") or {})
    for k in fixed:
        if k not in SPECS and k not in GEOMETRY:
            raise InputError(f"fixed.{k}", "unknown parameter")
        if any(r.name == k for r in vary):
            raise InputError(f"fixed.{k}", "is also in [vary]")
    Parameters({k: v for k, v in fixed.items() if k in SPECS})     # validates values
    solver = dict(data.get("solver") or {})
    solver_settings(solver)                                        # validates keys and ranges
    grown = c.get("grown_from", [])
    if not (isinstance(grown, list) and all(isinstance(g, int) and not isinstance(g, bool) for g in grown)
            and all(0 < a < b for a, b in zip(grown, list(grown[1:]) + [samples]))):
        raise InputError("campaign.grown_from", f"must be increasing sample counts in [1, samples = {samples}), "
                                                f"got {grown!r}")
    if grown and sampler != "sobol":
        raise InputError("campaign.grown_from", "only a Sobol design can grow (its points are prefix-stable)")
    steps = _checked_grid_table(data.get("steps"), "steps") if data.get("steps") is not None else {}
    if ("slow_rate" in steps) != ("slow_points" in steps):
        given, missing = ("slow_rate", "slow_points") if "slow_rate" in steps else ("slow_points", "slow_rate")
        raise InputError(f"steps.{missing}", f"is required with {given}: a slow moving segment needs both its "
                                             "rate bound and its interval count")
    design = _checked_design(data.get("design"), sampler, samples, vary)
    return CampaignSpec(name, samples, sampler, seed, mesh, cases, tuple(prots), tuple(vary),
                        tuple(sorted((k, float(v)) for k, v in fixed.items())), split,
                        tuple(sorted(solver.items())), float(output_rate), fields_samples, fields_snapshots,
                        grid_ints["min_points"], grid_ints["hold_points"], float(hold_first), tuple(grown),
                        tuple(sorted(steps.items())), design)


def _checked_design(table, sampler: str, samples: int, vary) -> tuple:
    """The [design] table of a listed sampler: per varied quantity ``samples`` finite values
    inside its range (InputError names ``design.NAME[i]``)."""
    if sampler != "listed":
        if table is not None:
            raise InputError("design", f"only with sampler = 'listed' (this spec samples by {sampler!r})")
        return ()
    if not isinstance(table, dict):
        raise InputError("design", "sampler = 'listed' needs a [design] table of every varied quantity's values")
    names = [r.name for r in vary]
    extra = sorted(set(table) - set(names))
    if extra:
        raise InputError(f"design.{extra[0]}", f"is not varied; the [vary] names are {', '.join(names) or 'none'}")
    out = []
    for r in vary:
        vals = table.get(r.name)
        if not isinstance(vals, list) or len(vals) != samples:
            got = f"{len(vals)} values" if isinstance(vals, list) else repr(vals)
            raise InputError(f"design.{r.name}", f"needs a list of samples = {samples} values, got {got}")
        for i, v in enumerate(vals):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not r.low <= v <= r.high:
                raise InputError(f"design.{r.name}[{i}]", f"allowed range is [{r.low:g}, {r.high:g}] ([vary.{r.name}]), "
                                                          f"got {v!r}")
        out.append((r.name, tuple(float(v) for v in vals)))
    return tuple(out)


def dumps(spec: CampaignSpec) -> str:
    """The spec as TOML text that :func:`parse` reads back to an equal spec (floats in
    ``repr``, which round-trips exactly)."""
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int):
            return repr(v)
        if isinstance(v, float):
            if not math.isfinite(v):
                raise ValueError(f"a spec holds finite numbers only, got {v!r}")
            return repr(v)
        if isinstance(v, str):
            return json.dumps(v)
        return "[" + ", ".join(val(x) for x in v) + "]"

    named = [p for p in spec.protocols if p.kind in ("relaxation", "cyclic") and not p.options]
    files = [dict(p.options)["path"] for p in spec.protocols if p.kind == "file"]
    tables = [p for p in spec.protocols if p.kind != "file" and p.options]
    if [p.label for p in named] + [Path(f).stem for f in files] + [p.label for p in tables] != [p.label for p in spec.protocols]:
        # parse() puts [campaign] protocols before the [[protocol]] tables
        raise ValueError("protocols named or in files must come before protocol tables to round-trip")
    c = {"name": spec.name, "samples": spec.samples, "sampler": spec.sampler, "seed": spec.seed, "mesh": spec.mesh,
         "cases": list(spec.cases), "protocols": [p.kind for p in named] + files, "split": list(spec.split),
         "output_rate": spec.output_rate, "fields_samples": spec.fields_samples,
         "fields_snapshots": spec.fields_snapshots, "min_points": spec.min_points, "hold_points": spec.hold_points,
         "hold_first": spec.hold_first}
    if spec.grown_from:
        c["grown_from"] = list(spec.grown_from)
    lines = ["[campaign]"] + [f"{k} = {val(v)}" for k, v in c.items()]
    for r in spec.vary:
        lines += ["", f"[vary.{r.name}]", f"low = {val(r.low)}", f"high = {val(r.high)}", f"scale = {val(r.scale)}"]
    for title, items in (("fixed", spec.fixed), ("solver", spec.solver), ("steps", spec.steps)):
        if items:
            lines += ["", f"[{title}]"] + [f"{k} = {val(v)}" for k, v in items]
    for p in tables:
        lines += ["", "[[protocol]]", f"kind = {val(p.kind)}"] + [f"{k} = {val(v)}" for k, v in p.options]
    if spec.design:
        lines += ["", "[design]"] + [f"{k} = {val(list(v))}" for k, v in spec.design]
    return "\n".join(lines) + "\n"


#: keys of a grid rule (datasets.grid.GridRule) with their allowed ranges, integral where ints
_GRID_KEYS = {"rate": (0.0, 100.0, "points per second"), "min_points": (1, 100000, "intervals"),
              "hold_points": (1, 100000, "intervals"), "hold_first": (0.0, 1000.0, "s"),
              "move_first": (0.0, 1000.0, "s"), "growth": (1.0, 10.0, ""),
              "move_last": (0.0, 1000.0, "s (last interval of a moving segment)"),
              "last_growth": (1.0, 10.0, "(of the intervals away from a moving segment's end)"),
              "slow_rate": (0.0, 10.0, "1/s (|d delta / dt| below which a moving segment is slow)"),
              "slow_points": (1, 100000, "intervals (on each slow moving segment)")}


def _checked_grid_table(table, where: str, keys=tuple(_GRID_KEYS)) -> dict:
    """The given keys of a grid rule table, each checked (InputError names ``where.key``)."""
    if not isinstance(table, dict):
        raise InputError(where, f"must be a table with keys {', '.join(keys)}")
    out = {}
    for k, v in table.items():
        if k not in keys:
            raise InputError(f"{where}.{k}", f"unknown key; allowed: {', '.join(keys)}")
        lo, hi, unit = _GRID_KEYS[k]
        if isinstance(lo, int):
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise InputError(f"{where}.{k}", f"must be an integer in [{lo}, {hi}] {unit}, got {v!r}")
        elif isinstance(v, bool) or not isinstance(v, (int, float)) or not lo < v <= hi:
            raise InputError(f"{where}.{k}", f"allowed range is ({lo:g}, {hi:g}] {unit}, got {v!r}")
        out[k] = v if isinstance(lo, int) else float(v)
    return out


def grows_from(spec: CampaignSpec, old: dict) -> bool:
    """Whether ``spec`` is the campaign ``old`` (a spec dictionary, e.g. of ``spec.json``
    or a campaign file) grown by more samples: the same in everything else, a Sobol
    design, and ``grown_from`` extending old's by old's sample count. Its first samples
    are then old's, value for value and label for label."""
    new = spec.as_dict()
    rest = ("samples", "grown_from")
    if {k: v for k, v in new.items() if k not in rest} != {k: v for k, v in old.items() if k not in rest}:
        return False
    n_old = int(old.get("samples", 0))
    return (spec.sampler == "sobol" and spec.samples > n_old
            and list(spec.grown_from) == list(old.get("grown_from", [])) + [n_old])


def load(path) -> CampaignSpec:
    path = Path(path)
    if not path.is_file():
        raise InputError("spec", f"file not found: {path}")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError("spec", f"{path} is not valid TOML: {exc}") from None
    try:
        return parse(data, path.parent)
    except InputError:
        raise
    except (TypeError, ValueError, AttributeError, KeyError, OverflowError) as exc:
        # a value of the wrong kind somewhere parse() does not name it
        raise InputError("spec", f"{path}: malformed spec ({type(exc).__name__}: {exc})") from None
