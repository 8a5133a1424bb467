"""An ensemble of multilayer perceptrons, trained together in torch, evaluated in numpy.

The members share the architecture and the data and differ in their seeded initial
weights; they are stacked along a leading axis and trained as one batched network
(``torch.baddbmm``), each with its own early stopping on the validation loss, so an
ensemble of five costs little more than one network. After training the weights are
plain numpy arrays: evaluation needs no torch and a model file holds only arrays.
"""
from __future__ import annotations

import dataclasses
import functools
import logging
import time

import numpy as np

from oomech.errors import InputError

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    members: int = 5
    #: five hidden layers: chosen on the validation split of the reference campaign (force
    #: NRMSE 0.46 / 0.40 / 0.36 / 0.36 % with 3 / 4 / 5 / 6 layers of 128, 0.36 % with 4 of 192)
    hidden: tuple = (128, 128, 128, 128, 128)
    lr: float = 3e-3
    lr_final: float = 3e-5
    weight_decay: float = 1e-7
    max_epochs: int = 6000
    patience: int = 600           # epochs without a better validation loss
    seed: int = 0
    threads: int | None = None    # torch intra-op threads (None: torch's default)
    #: the loss is the mean of |error| ** loss_power over the outputs (2: mean squared
    #: error); a higher power weighs the largest errors more, towards a max-error goal
    loss_power: float = 2.0

    def check(self) -> "TrainConfig":
        if not (isinstance(self.members, int) and 1 <= self.members <= 100):
            raise InputError("members", f"allowed range is [1, 100], got {self.members!r}")
        if not (isinstance(self.max_epochs, int) and 1 <= self.max_epochs <= 10 ** 7):
            raise InputError("epochs", f"allowed range is [1, 10000000], got {self.max_epochs!r}")
        if not all(isinstance(h, int) and 1 <= h <= 4096 for h in self.hidden) or not self.hidden:
            raise InputError("hidden", f"layer widths must be integers in [1, 4096], got {self.hidden!r}")
        if not 0.0 < self.lr <= 1.0:
            raise InputError("lr", f"allowed range is (0, 1], got {self.lr!r}")
        if not (isinstance(self.loss_power, (int, float)) and not isinstance(self.loss_power, bool)
                and 2.0 <= self.loss_power <= 16.0):
            raise InputError("loss_power", f"allowed range is [2, 16], got {self.loss_power!r}")
        return self


#: evaluation precisions: "float32" (the default of a prediction: half the bytes of weights
#: to stream, 1e-7 relative, far below the model's accuracy), "float64", and "auto":
#: float64 below :data:`AUTO_FLOAT32_ROWS` rows, for callers that take finite differences
#: of the outputs (the calibration's least-squares Jacobians), float32 above
PRECISIONS = ("float32", "float64", "auto")
AUTO_FLOAT32_ROWS = 512


def precision_dtype(precision: str, rows: int):
    """The numpy dtype that ``precision`` (one of :data:`PRECISIONS`) gives ``rows`` rows."""
    if precision not in PRECISIONS:
        raise InputError("precision", f"must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if precision == "auto":
        return np.float32 if rows >= AUTO_FLOAT32_ROWS else np.float64
    return np.float32 if precision == "float32" else np.float64


@dataclasses.dataclass(frozen=True)
class Ensemble:
    """Stacked weights: layers[i] = (W (M, n_in, n_out), b (M, 1, n_out)); SiLU between layers."""
    layers: tuple

    @property
    def members(self) -> int:
        return self.layers[0][0].shape[0]

    @functools.cached_property
    def _layers32(self) -> tuple:
        """float32 copies of the weights, made once (a single prediction streams every
        weight once, so casting per call would cost more than the products)."""
        return tuple((W.astype(np.float32), b.astype(np.float32)) for W, b in self.layers)

    def with_outputs(self, n_out: int, columns) -> "Ensemble":
        """A copy whose last layer has ``n_out`` outputs: this ensemble's output j becomes
        output ``columns[j]``, the others have zero weights and biases (so they start at
        zero: a learned time warp added to a trained model starts at the identity)."""
        columns = np.asarray(columns, int)
        W0, b0 = self.layers[-1]
        if columns.shape != (W0.shape[-1],) or np.unique(columns).size != columns.size \
                or columns.min(initial=0) < 0 or columns.max(initial=0) >= n_out:
            raise ValueError(f"columns must be {W0.shape[-1]} distinct outputs in [0, {n_out}), got {columns.tolist()}")
        W = np.zeros(W0.shape[:-1] + (n_out,))
        b = np.zeros(b0.shape[:-1] + (n_out,))
        W[..., columns] = W0
        b[..., columns] = b0
        return Ensemble(self.layers[:-1] + ((W, b),))

    def __call__(self, U, precision: str = "auto", chunk: int = 1024) -> np.ndarray:
        """(n, d) unit inputs -> (M, n, k) outputs of every member, in the dtype that
        ``precision`` gives n rows (:func:`precision_dtype`). Large batches go through the
        layers ``chunk`` rows at a time, into buffers made once, so that the activations
        stay in cache between the products and the SiLU passes (a row's outputs do not
        depend on the chunking beyond round-off)."""
        U = np.asarray(U, float)
        n = U.shape[0]
        dt = precision_dtype(precision, n)
        layers = self._layers32 if dt is np.float32 else self.layers
        M, last = self.members, len(layers) - 1
        out = np.empty((M, n, layers[-1][0].shape[-1]), dt)
        c = max(1, min(int(chunk), n))
        widths = [W.shape[-1] for W, _ in layers[:-1]]
        bufs = [np.empty((M, c, w), dt) for w in widths]
        e_buf = np.empty((M, c, max(widths, default=1)), dt)
        U = U.astype(dt)
        for r0 in range(0, n, c):
            r = slice(r0, min(r0 + c, n))
            k = r.stop - r.start
            h = np.ascontiguousarray(np.broadcast_to(U[r], (M, k, U.shape[1])))
            for i, (W, b) in enumerate(layers):
                o = out[:, r] if i == last else bufs[i][:, :k]
                np.matmul(h, W, out=o)
                o += b
                if i < last:                             # SiLU h / (1 + exp(-h)), in place
                    e = e_buf[:, :k, :o.shape[-1]]
                    np.negative(o, out=e)
                    np.exp(e, out=e)
                    e += 1.0
                    o /= e
                h = o
        return out


@dataclasses.dataclass(frozen=True)
class TrainResult:
    ensemble: Ensemble
    train_loss: np.ndarray        # (epochs, M)
    val_loss: np.ndarray          # (epochs, M)
    best_epoch: np.ndarray        # (M,)
    seconds: float


def glorot_layers(sizes, members: int, generator=None, dtype=None) -> list:
    """Trainable torch tensors [W_1, b_1, W_2, b_2, ...] of an ensemble of MLPs with layer
    widths ``sizes``: W_i (members, sizes[i-1], sizes[i]) Glorot-uniform, one draw per
    member (from ``generator``, torch's global one if None), b_i (members, 1, sizes[i]) zero."""
    import torch

    dt = torch.float64 if dtype is None else dtype
    params = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        bound = np.sqrt(6.0 / (a + b))
        W = (torch.rand((members, a, b), generator=generator, dtype=dt) * 2 - 1) * bound
        params += [W.requires_grad_(), torch.zeros((members, 1, b), dtype=dt, requires_grad=True)]
    return params


def forward(params, inp):
    """Every member's outputs (members, n, k) for inputs ``inp`` (n, d), torch: affine
    layers with SiLU between them (the arithmetic of :meth:`Ensemble.__call__`)."""
    import torch

    h = inp.expand(params[0].shape[0], *inp.shape)
    for i in range(0, len(params), 2):
        h = torch.baddbmm(params[i + 1], h, params[i])
        if i + 2 < len(params):
            h = torch.nn.functional.silu(h)
    return h


def train_ensemble(U, C, U_val, C_val, config: TrainConfig = TrainConfig(), progress=None, head=None,
                   n_out: int | None = None, zero_from: int | None = None, init: Ensemble | None = None) -> TrainResult:
    """Fit outputs ``C`` (n, k) from unit inputs ``U`` (n, d); inputs are never modified.

    The loss is the mean squared error of the outputs as given (the caller scales them).
    ``progress(epoch, max_epochs, train, val)`` is called every few epochs. With ``head``
    (a torch function of the (M, n, n_out) network outputs, default the identity), the
    loss compares ``head(outputs)`` with ``C``; the network then has ``n_out`` outputs,
    and those from column ``zero_from`` on start with zero weights (a learned time warp
    starts at the identity, :mod:`oomech.surrogate.warp`). ``init``: an ensemble of the
    same members and layer shapes to start from instead of a random draw (a start model
    with fewer outputs is widened first, :meth:`Ensemble.with_outputs`).
    """
    import torch

    config.check()
    if config.threads:
        torch.set_num_threads(config.threads)
    g = torch.Generator().manual_seed(config.seed)
    M = config.members
    dt = torch.float64
    x = torch.as_tensor(np.asarray(U, float), dtype=dt)
    y = torch.as_tensor(np.asarray(C, float), dtype=dt)
    xv = torch.as_tensor(np.asarray(U_val, float), dtype=dt)
    yv = torch.as_tensor(np.asarray(C_val, float), dtype=dt)
    sizes = (x.shape[1],) + tuple(config.hidden) + (y.shape[1] if n_out is None else int(n_out),)
    params = glorot_layers(sizes, M, generator=g)
    if zero_from is not None:
        with torch.no_grad():
            params[-2][..., zero_from:] = 0.0
    if init is not None:
        shapes = [W.shape[1:] for W, _ in init.layers]
        want = [tuple(p.shape[1:]) for p in params[::2]]
        if init.members != M or [tuple(a) for a in shapes] != want:
            raise InputError("init", f"needs {M} members of layers {want}, got {init.members} of {shapes}")
        with torch.no_grad():
            for (W0, b0), W, b in zip(init.layers, params[::2], params[1::2]):
                W[...] = torch.as_tensor(W0, dtype=dt)
                b[...] = torch.as_tensor(b0, dtype=dt)
    opt = torch.optim.AdamW(params, lr=config.lr, weight_decay=config.weight_decay)
    gamma = (config.lr_final / config.lr) ** (1.0 / max(config.max_epochs, 1))
    sched = torch.optim.lr_scheduler.ExponentialLR(opt, gamma)

    def fwd(inp):
        h = forward(params, inp)
        return h if head is None else head(h)

    best = torch.full((M,), float("inf"), dtype=dt)
    best_epoch = np.zeros(M, int)
    best_params = [p.detach().clone() for p in params]
    tl, vl = [], []
    t0 = time.perf_counter()
    epoch = 0
    power = float(config.loss_power)

    def loss(e):                                        # (M, n, k) errors -> (M,) losses
        return (e.square() if power == 2.0 else e.abs() ** power).mean(dim=(1, 2))

    for epoch in range(config.max_epochs):
        opt.zero_grad()
        per_member = loss(fwd(x) - y)
        per_member.sum().backward()
        opt.step()
        sched.step()
        with torch.no_grad():
            v = loss(fwd(xv) - yv) if xv.shape[0] else per_member.detach()
            better = v < best
            if better.any():
                best = torch.where(better, v, best)
                idx = better.nonzero().flatten()
                for bp, p in zip(best_params, params):
                    bp[idx] = p.detach()[idx]
                best_epoch[idx.numpy()] = epoch
        tl.append(per_member.detach().numpy().copy())
        vl.append(v.numpy().copy())
        if progress is not None and (epoch % 50 == 0 or epoch == config.max_epochs - 1):
            progress(epoch + 1, config.max_epochs, float(per_member.detach().mean()), float(v.mean()))
        if epoch - best_epoch.max() > config.patience:
            break
    layers = tuple((best_params[i].numpy().copy(), best_params[i + 1].numpy().copy())
                   for i in range(0, len(best_params), 2))
    secs = time.perf_counter() - t0
    log.info("ensemble of %d trained: %d epochs, %.1f s, best validation MSE %.3g", M, epoch + 1, secs,
             float(best.mean()))
    return TrainResult(Ensemble(layers), np.array(tl), np.array(vl), best_epoch, secs)
