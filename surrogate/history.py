"""A surrogate of loading histories (issue 49, item 2; first slice): a recurrent network
whose hidden state plays the part of the model's internal variables (fibre relaxation,
fluid pressure), stepped along a history's output grid.

At output point k of a history the input is the strain delta_k, its rate over the step,
the step's length (log), the sample's inputs in the unit box and the load case; the
output is the force and the ZP and OP volumes at that point, standardised. The network is
a gated recurrent unit (``torch.nn.GRU``) and a linear read-out; an ensemble of members
that differ in their seeded initial weights gives the spread.

:class:`Sequences` holds the training histories (any grid per history); :func:`train`
fits an ensemble with early stopping on a validation set; :class:`HistoryModel` predicts
the curves of new histories on their own points, and saves to / loads from an ``.npz``
of plain arrays (no code in a file is ever executed).
"""
from __future__ import annotations

import dataclasses
import functools
import json
import logging
import time as _time
import zipfile

import numpy as np

from oomech import jit, npzfile, schema
from oomech.datasets import grid as grid_mod
from oomech.datasets import inputs
from oomech.errors import InputError
from oomech.fom import protocol as protocol_mod
from oomech.fom.histories import HistoryClass
from oomech.fom.mesh import Geometry
from oomech.surrogate import metrics as metrics_mod
from oomech.surrogate.curves import InputBox, box_of

log = logging.getLogger(__name__)

FORMAT = "oomech-history-surrogate"
FORMAT_VERSION = 1
OUTPUTS = ("force", "volume_zp", "volume_op")
#: strain rate (1/s) of unit input: 10 um/s on a 130 um specimen is about 0.077 /s
RATE_SCALE = 0.08
#: step lengths enter as log10(dt + DT_FLOOR) / 3 (the first point's dt is 0)
DT_FLOOR = 1e-3
#: histories per forward pass in :meth:`HistoryModel.predict` (sorted by length, so a pass
#: pads little; bounds the memory of the padded arrays)
PREDICT_CHUNK = 256


@dataclasses.dataclass(frozen=True)
class Sequences:
    """Histories with their responses: per history the case index (into ``cases``), its
    inputs in the unit box ``u`` (n_in,), and over its own output points the time (s),
    strain delta and the outputs (L, 3): force (uN), V_ZP / V0, V_OP / V0."""
    cases: tuple
    case: np.ndarray
    u: np.ndarray
    time: tuple
    delta: tuple
    outputs: tuple

    @property
    def n(self) -> int:
        return len(self.time)

    def subset(self, idx) -> "Sequences":
        idx = list(np.asarray(idx, int))
        return Sequences(self.cases, self.case[idx], self.u[idx], tuple(self.time[i] for i in idx),
                         tuple(self.delta[i] for i in idx), tuple(self.outputs[i] for i in idx))


def from_campaign(ds):
    """(Sequences, InputBox) of a validated history campaign (each sample's history of
    kind "history", :mod:`oomech.datasets.campaign`): one sequence per converged (sample,
    case), in sample order within each case; the inputs in the spec's unit box."""
    box = box_of(json.loads(ds.attrs["spec"]))
    names = box.names
    X = np.stack([ds[f"param_{n}"].values.astype(float) for n in names], axis=1)
    U = box.to_unit(X)
    cases = tuple(json.loads(ds.attrs["cases"]))
    prots = json.loads(ds.attrs["protocols"])
    if prots != ["history"]:
        raise InputError("campaign", f"a history surrogate learns a campaign of one history protocol, got {prots}")
    case, u, ts, dl, outs, split = [], [], [], [], [], []
    for c, name in enumerate(cases):
        tag = f"{name}_history"
        for i in range(ds.sizes["sample"]):
            L = int(ds[f"length_{tag}"].values[i])
            if str(ds[f"status_{tag}"].values[i]) != "ok" or L < 2:
                continue
            case.append(c)
            u.append(U[i])
            ts.append(ds[f"time_{tag}"].values[i, :L].astype(float))
            dl.append(ds[f"delta_{tag}"].values[i, :L].astype(float))
            outs.append(np.column_stack([ds[f"{q}_{tag}"].values[i, :L].astype(float) for q in OUTPUTS]))
            split.append(str(ds.split.values[i]))
    seqs = Sequences(cases, np.array(case, int), np.array(u, float).reshape(-1, len(names)), tuple(ts), tuple(dl),
                     tuple(outs))
    return seqs, box, np.array(split)


def n_features(n_in: int, n_cases: int) -> int:
    """The width of :func:`features`: strain, rate, log step, the inputs, the case one-hot."""
    return 3 + n_in + n_cases


def features(time, delta, u, case: int, n_cases: int, out=None) -> np.ndarray:
    """The network's input at every output point of one history, (L, 3 + n_in + n_cases),
    written into ``out`` where given (an array of that shape)."""
    t, d = np.asarray(time, float), np.asarray(delta, float)
    dt = np.diff(t, prepend=t[0])
    rate = np.divide(np.diff(d, prepend=d[0]), dt, out=np.zeros_like(d), where=dt > 0)
    u = np.asarray(u, float)
    X = np.empty((t.size, n_features(u.size, n_cases))) if out is None else out
    X[:, 0] = d
    X[:, 1] = rate / RATE_SCALE
    X[:, 2] = np.log10(dt + DT_FLOOR) / 3.0
    X[:, 3:3 + u.size] = u
    X[:, 3 + u.size:] = 0.0
    X[:, 3 + u.size + case] = 1.0
    return X


@dataclasses.dataclass(frozen=True)
class HistoryConfig:
    members: int = 3
    hidden: int = 64
    layers: int = 2
    lr: float = 3e-3
    lr_final: float = 1e-4
    max_epochs: int = 400
    patience: int = 60
    batch: int = 32
    seed: int = 0
    threads: int | None = 1             # torch intra-op threads while training (None: torch's default)


def _padded(seqs: Sequences, mean, sd, targets: bool = True):
    """Padded inputs (n, Lmax, n_feat), standardised targets (n, Lmax, 3; None without
    ``targets``) and the mask."""
    L = max(t.size for t in seqs.time)
    X = np.zeros((seqs.n, L, n_features(seqs.u.shape[1], len(seqs.cases))), np.float32)
    Y = np.zeros((seqs.n, L, len(OUTPUTS)), np.float32) if targets else None
    M = np.zeros((seqs.n, L), bool)
    for i in range(seqs.n):
        n = seqs.time[i].size
        features(seqs.time[i], seqs.delta[i], seqs.u[i], int(seqs.case[i]), len(seqs.cases), out=X[i, :n])
        if targets:
            Y[i, :n] = (np.asarray(seqs.outputs[i], float) - mean) / sd
        M[i, :n] = True
    return X, Y, M


def _forward(compiled, w: dict, X, lengths) -> np.ndarray:
    """The member of packed weights ``w`` (:meth:`HistoryModel._packed`) on padded inputs X
    (n, L, features), each history over its own ``lengths`` points only (compiled,
    ``_history_jit``); rows beyond a history's length are zero (masked by the callers)."""
    out = np.zeros(X.shape[:2] + (w["WoT"].shape[1],), np.float32)
    compiled.forward(X, lengths, w["W0T"], w["WiT"], w["b_i"], w["WhT"], w["b_h"], w["WoT"], w["b_o"], out)
    return out


def _module(n_feat, cfg: HistoryConfig):
    import torch

    class Net(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.gru = torch.nn.GRU(n_feat, cfg.hidden, num_layers=cfg.layers, batch_first=True)
            self.out = torch.nn.Linear(cfg.hidden, len(OUTPUTS))

        def forward(self, x):
            h, _ = self.gru(x)
            return self.out(h)

    return Net()


@dataclasses.dataclass(frozen=True)
class HistoryModel:
    """A trained ensemble: its members' weights (name -> array, torch's parameter names),
    the output scaling, the cases, the input box (``box``: names, low, high, log; the unit
    coordinates the network takes), the history class it learned (``history_class``: the
    fields of :class:`oomech.fom.histories.HistoryClass`) and the output grid's rule
    (``grid``: :class:`oomech.datasets.grid.GridRule`'s fields)."""
    cases: tuple
    names: tuple
    config: HistoryConfig
    mean: np.ndarray
    sd: np.ndarray
    members: tuple                    # per member: dict of arrays
    meta: dict = dataclasses.field(default_factory=dict)
    box: object = None                # surrogate.curves.InputBox
    history_class: dict = dataclasses.field(default_factory=dict)
    grid: dict = dataclasses.field(default_factory=dict)

    def to_dataset(self, case, protocol, params=None, sample_rate: float = 10.0):
        """The run Dataset (:mod:`oomech.schema`) of one specimen under ``protocol`` (a
        Protocol, a named protocol or a two-column file), with the ensemble spread
        ``<output>_std``. Refused, naming what is outside: a case the model does not know,
        inputs outside its box, a history outside its class."""
        if case not in self.cases:
            raise InputError("case", f"the history model knows {', '.join(self.cases)}, got {case!r}")
        vals = dict(params or {})
        unknown = sorted(set(vals) - set(self.names))
        if unknown:
            raise InputError("params", f"{unknown[0]!r} is not an input of the history model (inputs: "
                                       f"{', '.join(self.names)})")
        vals = inputs.defaults([n for n in self.names if n not in vals]) | vals
        X = np.array([[float(vals[n]) for n in self.names]])
        outside = self.box.outside(X)
        if outside:
            raise InputError("params", "outside the history model's box: " + "; ".join(outside))
        geo = inputs.defaults(["D", "t_zp"]) | {k: vals[k] for k in ("D", "t_zp") if k in vals}
        geometry = Geometry(geo["D"], geo["t_zp"])
        prot = protocol if isinstance(protocol, protocol_mod.Protocol) else protocol_mod.named(protocol, geometry.D)
        HistoryClass(**self.history_class).check(prot, geometry.D)
        ts = self.grid_times(prot)
        seqs = Sequences(self.cases, np.array([self.cases.index(case)]), self.box.to_unit(X), (ts,), (prot(ts),),
                         (np.zeros((ts.size, 3)),))
        (mean,), (sd,) = self.predict(seqs, spread=True)
        outputs = {q: mean[:, j] for j, q in enumerate(OUTPUTS)}
        t = schema.output_times(ts[-1], sample_rate)
        spread = {f"{q}_std": schema.variable("time", np.interp(t, ts, sd[:, j]), schema.OUTPUTS[q][0],
                                              f"ensemble spread of {q}")
                  for j, q in enumerate(OUTPUTS)}
        table = {k: v for k, v in vals.items() if k not in ("D", "t_zp")}
        return schema.run_dataset("history", case, prot, geometry, table, ts, outputs, sample_rate=sample_rate,
                                  time_variables=spread, attrs={"members": len(self.members),
                                                                "dataset_hash": self.meta.get("dataset_hash", "")})

    def grid_times(self, protocol) -> np.ndarray:
        """The model's output points (s) on ``protocol``: its grid rule on the protocol's segments."""
        return grid_mod.times(protocol, grid_mod.unit_nodes(protocol, grid_mod.GridRule(**self.grid)))

    def refusal(self, case: str, protocol, geometry: dict, rtol: float = 0.02) -> str:
        """'' where the model answers for ``case`` under ``protocol`` (a Protocol) at
        ``geometry`` (D and t_zp, um), else why not: a case it does not know, a history
        outside its class, a geometry outside its box (or, for a geometry the box does
        not hold, off the value it was trained at by more than ``rtol``)."""
        if case not in self.cases:
            return f"it knows the cases {', '.join(self.cases)}, not {case}"
        why = self.box.geometry_refusal(geometry, inputs.defaults(list(geometry)), rtol)
        if why:
            return why
        outside = HistoryClass(**self.history_class).outside(protocol, float(geometry.get("D", inputs.defaults(["D"])["D"])))
        return "its history is outside the model's class: " + "; ".join(outside) if outside else ""

    @functools.cached_property
    def _packed(self) -> list:
        """The members' weights packed for the compiled path: contiguous float32, every
        matrix transposed, the layers stacked (see ``_history_jit.forward``)."""
        L, H = self.config.layers, self.config.hidden

        def f32(a):
            return np.ascontiguousarray(np.asarray(a, np.float32))
        out = []
        for w in self.members:
            out.append({"W0T": f32(w["gru.weight_ih_l0"].T),
                        "WiT": f32(np.stack([w[f"gru.weight_ih_l{k}"].T for k in range(1, L)]) if L > 1
                                   else np.zeros((0, H, 3 * H))),
                        "b_i": f32(np.stack([w[f"gru.bias_ih_l{k}"] for k in range(L)])),
                        "WhT": f32(np.stack([w[f"gru.weight_hh_l{k}"].T for k in range(L)])),
                        "b_h": f32(np.stack([w[f"gru.bias_hh_l{k}"] for k in range(L)])),
                        "WoT": f32(w["out.weight"].T), "b_o": f32(w["out.bias"])})
        return out

    @functools.cached_property
    def _nets(self) -> list:
        """The members as torch modules, built once per model."""
        import torch

        n_feat = n_features(len(self.names), len(self.cases))
        nets = []
        for w in self.members:
            net = _module(n_feat, self.config)
            net.load_state_dict({k: torch.from_numpy(np.asarray(v, np.float32)) for k, v in w.items()})
            net.eval()
            nets.append(net)
        return nets

    def predict(self, seqs: Sequences, spread: bool = False, member: int | None = None):
        """Outputs (L_i, 3) of every history of ``seqs`` (its outputs unused), the ensemble
        mean (``member``: that member's alone); with ``spread``, also the members' standard
        deviation."""
        if tuple(seqs.cases) != tuple(self.cases):
            raise InputError("case", f"the model knows the cases {list(self.cases)}, got {list(seqs.cases)}")
        if member is not None and not (isinstance(member, (int, np.integer)) and 0 <= member < len(self.members)):
            raise InputError("member", f"allowed range is integers 0 to {len(self.members) - 1}, got {member!r}")
        which = range(len(self.members)) if member is None else [member]
        compiled = jit.module("oomech.surrogate._history_jit")
        mean, spreads = [None] * seqs.n, [None] * seqs.n
        order = np.argsort([t.size for t in seqs.time], kind="stable")
        for lo in range(0, seqs.n, PREDICT_CHUNK):          # similar lengths together: little padding
            idx = order[lo:lo + PREDICT_CHUNK]
            sub = seqs.subset(idx)
            X, _, M = _padded(sub, self.mean, self.sd, targets=False)
            if compiled is not None:
                lengths = M.sum(axis=1).astype(np.int64)
                outs = np.stack([_forward(compiled, self._packed[j], X, lengths) for j in which])
            else:
                import torch

                with torch.no_grad():
                    outs = np.stack([self._nets[j](torch.from_numpy(X)).numpy() for j in which])
            outs = outs * self.sd + self.mean
            mu, sd = outs.mean(axis=0), outs.std(axis=0)
            for k, i in enumerate(idx):
                n = sub.time[k].size
                mean[i], spreads[i] = mu[k, :n], sd[k, :n]
        return (mean, spreads) if spread else mean

    def save(self, path):
        arrays = {"mean": self.mean, "sd": self.sd, "box_low": self.box.low, "box_high": self.box.high,
                  "box_log": self.box.log.astype(np.int8)}
        for j, w in enumerate(self.members):
            for k, v in w.items():
                arrays[f"m{j}:{k}"] = np.asarray(v, np.float32)
        header = {"format": FORMAT, "format_version": FORMAT_VERSION, "cases": list(self.cases),
                  "names": list(self.names), "config": dataclasses.asdict(self.config), "members": len(self.members),
                  "keys": sorted(self.members[0]), "meta": self.meta, "history_class": self.history_class,
                  "grid": self.grid}
        return npzfile.write(path, arrays, header)


def untrained(cases, box, config: HistoryConfig = HistoryConfig(), history_class: dict | None = None,
              grid: dict | None = None) -> HistoryModel:
    """A model of ``config``'s size with seeded initial weights and unit output scaling (its
    predictions mean nothing): for timing a forward pass, which does not depend on the
    weights' values, and for tests of the plumbing."""
    import torch

    torch.manual_seed(config.seed)
    n_feat = n_features(len(box.names), len(cases))
    members = tuple({k: v.detach().numpy().copy() for k, v in _module(n_feat, config).state_dict().items()}
                    for _ in range(config.members))
    return HistoryModel(tuple(cases), tuple(box.names), config, np.zeros(len(OUTPUTS)), np.ones(len(OUTPUTS)),
                        members, {}, box, dict(history_class or {}), dict(grid or {}))


def is_history_file(path) -> bool:
    """Whether ``path`` is a history-surrogate file (its header's format), without loading it."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return "header" in z.files and json.loads(str(z["header"])).get("format") == FORMAT
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, KeyError, AttributeError):
        return False


def load(path) -> HistoryModel:
    """Read a history-surrogate file (plain arrays and a JSON header; refused by name when
    foreign, truncated or incomplete)."""
    arrays, h = npzfile.read(path, "model", FORMAT, FORMAT_VERSION, "history surrogate")
    npzfile.check_header(h, {"cases": list, "names": list, "config": dict, "members": int, "keys": list, "meta": dict,
                             "history_class": dict, "grid": dict}, path, "model")
    want = ["mean", "sd", "box_low", "box_high", "box_log"]
    want += [f"m{j}:{k}" for j in range(h["members"]) for k in h["keys"]]
    npzfile.require(arrays, want, path, "model")
    fields = {f.name for f in dataclasses.fields(HistoryConfig)}
    if set(h["config"]) != fields:
        raise InputError("model", f"{path}: config keys {sorted(h['config'])}, expected {sorted(fields)}")
    members = tuple({k: arrays[f"m{j}:{k}"] for k in h["keys"]} for j in range(h["members"]))
    box = InputBox(tuple(h["names"]), arrays["box_low"], arrays["box_high"], arrays["box_log"].astype(bool))
    return HistoryModel(tuple(h["cases"]), tuple(h["names"]), HistoryConfig(**h["config"]), arrays["mean"],
                        arrays["sd"], members, h["meta"], box, h["history_class"], h["grid"])


def train(seqs: Sequences, val: Sequences, box, config: HistoryConfig = HistoryConfig(), progress=None,
          history_class: dict | None = None, grid: dict | None = None, meta: dict | None = None):
    """An ensemble fitted to ``seqs`` (Adam, cosine learning rate, masked mean squared error
    on the standardised outputs), each member stopped at its best validation loss on
    ``val``. ``box``: the InputBox of the sequences' unit inputs; ``history_class`` and
    ``grid``: the class and output-grid rule the model will answer for (default: the
    campaign defaults). Returns (HistoryModel, per-member best validation loss)."""
    import torch

    if seqs.n == 0 or val.n == 0:
        raise InputError("train", "needs training and validation histories")
    allv = np.concatenate([np.asarray(o, float) for o in seqs.outputs])
    mean, sd = allv.mean(axis=0), np.maximum(allv.std(axis=0), 1e-9)
    X, Y, M = (torch.from_numpy(a) for a in _padded(seqs, mean, sd))
    Xv, Yv, Mv = (torch.from_numpy(a) for a in _padded(val, mean, sd))
    t0 = _time.perf_counter()
    before = torch.get_num_threads()
    if config.threads:                 # torch's intra-op threads (small recurrent steps: 1 is fastest)
        torch.set_num_threads(config.threads)
    try:
        members, best_losses = _fit(X, Y, M, Xv, Yv, Mv, config, progress, t0)
    finally:
        torch.set_num_threads(before)
    hc = dataclasses.asdict(HistoryClass(**(history_class or {})))
    gr = dataclasses.asdict(grid_mod.GridRule(**(grid or {})))
    return HistoryModel(tuple(seqs.cases), tuple(box.names), config, mean, sd, tuple(members), dict(meta or {}), box,
                        hc, gr), best_losses


def _fit(X, Y, M, Xv, Yv, Mv, config, progress, t0):
    import torch

    members, best_losses = [], []
    for j in range(config.members):
        torch.manual_seed(config.seed + j)
        net = _module(X.shape[2], config)
        opt = torch.optim.Adam(net.parameters(), lr=config.lr)
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, config.max_epochs, eta_min=config.lr_final)
        gen = torch.Generator().manual_seed(config.seed + 1000 + j)
        best, best_state, since = np.inf, None, 0
        for epoch in range(config.max_epochs):
            net.train()
            for b in torch.randperm(X.shape[0], generator=gen).split(config.batch):
                opt.zero_grad()
                e = (net(X[b]) - Y[b])[M[b]]
                loss = (e ** 2).mean()
                loss.backward()
                opt.step()
            sched.step()
            net.eval()
            with torch.no_grad():
                v = float(((net(Xv) - Yv)[Mv] ** 2).mean())
            if v < best:
                best, since = v, 0
                best_state = {k: t.detach().clone().numpy() for k, t in net.state_dict().items()}
            else:
                since += 1
                if since >= config.patience:
                    break
            if progress is not None:
                progress(j, epoch, v, _time.perf_counter() - t0)
        members.append(best_state)
        best_losses.append(best)
        log.info("history member %d: best validation loss %.4g after %d epochs", j, best, epoch + 1)
    return members, best_losses


def metrics(model: HistoryModel, seqs: Sequences) -> dict:
    """Errors of ``model`` on ``seqs`` (their outputs the reference): force NRMSE per history
    (RMS error over the curve's peak |F|; median and max), force max error (% of the peak)
    and the largest V_ZP error (pp); None where ``seqs`` is empty."""
    if seqs.n == 0:
        return None
    pairs = list(zip(model.predict(seqs), seqs.outputs))          # one history each: (1, L) curves
    nr = [float(metrics_mod.force_nrmse(p[:, 0], o[:, 0])[0]) for p, o in pairs]
    fmax = [float(metrics_mod.curve_errors(p[:, 0], o[:, 0], "force")[0]) for p, o in pairs]
    vz = [float(metrics_mod.curve_errors(p[:, 1], o[:, 1], "volume_zp")[0]) for p, o in pairs]
    return {"histories": seqs.n, "force_nrmse_median": float(np.median(nr)), "force_nrmse_max": float(np.max(nr)),
            "force_max_error": float(np.max(fmax)), "volume_zp_max_error_pp": float(np.max(vz))}


def train_campaign(ds, config: HistoryConfig = HistoryConfig(), progress=None):
    """A history model trained on a history campaign's training split, stopped on its
    validation split, answering for the campaign's history class and output grid. Returns
    (HistoryModel, metrics on the validation and test splits)."""
    spec = json.loads(ds.attrs["spec"])
    seqs, box, split = from_campaign(ds)
    (prot,) = spec["protocols"]
    history_class = {k: v for k, v in prot["options"] if k != "seed"}
    grid = {"rate": spec["output_rate"], "min_points": spec["min_points"], "hold_points": spec["hold_points"],
            "hold_first": spec["hold_first"]}
    parts = {k: seqs.subset(np.nonzero(split == k)[0]) for k in ("train", "validation", "test")}
    for k in ("train", "validation"):
        if parts[k].n == 0:
            raise InputError("campaign", f"no converged {k} histories to train on")
    meta = {"dataset_hash": str(ds.attrs.get("spec_hash", "")), "fom_revision": int(ds.attrs.get("fom_revision", 1)),
            "solver": dict(spec.get("solver", [])), "mesh": spec.get("mesh"), "n_train": parts["train"].n}
    model, best = train(parts["train"], parts["validation"], box, config, progress, history_class, grid, meta)
    return model, {"validation": metrics(model, parts["validation"]), "test": metrics(model, parts["test"]),
                   "n_train": parts["train"].n, "best_validation_loss": best}
