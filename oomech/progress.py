"""One progress display for long work (simulate, dataset generate, surrogate train,
calibrate): a rich progress bar when the output is a terminal and rich is installed,
plain log lines (at most one every ``every`` seconds, and the last) otherwise.

    with Progress("simulate", total=316.3, unit="s") as p:
        p.update(12.5)                  # done so far, in ``unit``
"""
from __future__ import annotations

import logging
import math
import sys
import time

log = logging.getLogger("oomech")


def _rich_available() -> bool:
    try:
        import rich.progress  # noqa: F401
    except ImportError:
        return False
    return True


class Progress:
    def __init__(self, what: str, total: float | None, unit: str = "", stream=None, every: float = 5.0,
                 terminal: bool | None = None):
        self.what, self.total, self.unit, self.every = what, total, unit, every
        self.stream = sys.stderr if stream is None else stream
        tty = bool(getattr(self.stream, "isatty", lambda: False)()) if terminal is None else terminal
        self.rich = tty and _rich_available()
        self._bar = None
        self._t0 = self._last = None
        self.start = 0.0            # work done before this run (a resumed job), not in its rate

    def __enter__(self):
        self._t0 = time.perf_counter()
        self._last = -math.inf
        if self.rich:
            from rich.console import Console
            from rich.progress import BarColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn
            from rich.progress import Progress as RichProgress
            self._bar = RichProgress(TextColumn("{task.description}"), BarColumn(),
                                     TextColumn("{task.completed:.4g}/{task.total:.4g} " + self.unit),
                                     TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                                     TextColumn("{task.fields[info]}"),
                                     console=Console(file=self.stream, force_terminal=True), transient=False)
            self._bar.start()
            self._task = self._bar.add_task(self.what, total=self.total, info="")
        return self

    def update(self, done: float, info: str = "", total: float | None = None, start: float | None = None) -> None:
        """Report ``done`` (of ``total``, which a caller may give or change here); ``start``:
        the part of it done before this run began (a resumed job), which the ETA's rate
        leaves out."""
        if total is not None:
            self.total = total
        if start is not None:
            self.start = start
        if self._bar is not None:
            self._bar.update(self._task, completed=done, info=info, total=self.total)
            return
        now = time.perf_counter()
        if self._t0 is None:                       # used without ``with``: plain lines
            self._t0, self._last = now, -math.inf
        final = self.total is not None and done >= self.total
        if now - self._last < self.every and not final:
            return
        self._last = now
        log.info("%s", self.line(done, now - self._t0, info))

    def line(self, done: float, elapsed: float, info: str = "") -> str:
        """The plain progress line: done (of total), percentage, elapsed time, ETA."""
        u = f" {self.unit}" if self.unit else ""
        if self.total:
            frac = min(done / self.total, 1.0)
            rate = (done - self.start) / elapsed if elapsed > 0 else 0.0
            eta = max(self.total - done, 0.0) / rate if rate > 0 else math.nan
            head = f"{self.what}: {done:.4g} / {self.total:.4g}{u} ({100 * frac:.1f} %)"
            tail = f", elapsed {elapsed:.0f} s, ETA {eta:.0f} s"
        else:
            head, tail = f"{self.what}: {done:.4g}{u}", f", elapsed {elapsed:.0f} s"
        return head + tail + (f"; {info}" if info else "")

    def __exit__(self, *exc):
        if self._bar is not None:
            self._bar.stop()
        return False


def epoch_progress(bar=None):
    """The training's progress(epoch, total, train loss, validation loss) on ``bar`` (a
    Progress; default plain log lines)."""
    bar = Progress("surrogate train", None, "epochs", terminal=False) if bar is None else bar

    def progress(epoch, total, train_loss, val_loss):
        bar.update(epoch, f"train {train_loss:.3e}, validation {val_loss:.3e} (ETA at most: early stopping)",
                   total=total)
    return progress
