"""A pool of worker processes for batches of independent FOM runs.

Calibration with the FOM in the loop (a Jacobian is one run per free parameter and
target) and the discrepancy workflow (one fit per candidate) run batches of FOM
simulations that do not depend on each other. :class:`Workers` maps a function over such
a batch on ``n`` spawned processes (a spawned process imports the package afresh: no
forked numba or BLAS state), started at the first batch of more than one job and kept
for the later ones (starting one costs about a FOM run of a short protocol), until
:meth:`close` or the end of a ``with`` block. With ``n = 1`` or a single job it runs in
this process. Results come back in the order of the jobs. A worker whose parent has gone
(the command was killed) exits within a second instead of running the jobs left queued.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor

from oomech.errors import InputError


def _exit_with_parent(parent: int, period: float = 1.0) -> None:
    """Worker initializer: a daemon thread that ends this process once ``parent`` is no
    longer its parent (killed parents leave spawned workers behind, adopted by init)."""
    def watch():
        while os.getppid() == parent:
            time.sleep(period)
        os._exit(1)
    threading.Thread(target=watch, daemon=True, name="exit-with-parent").start()


def default_count() -> int:
    """Two workers where there are two cores or more (the machines this runs on), else one."""
    return max(1, min(2, os.cpu_count() or 1))


class Workers:
    def __init__(self, n: int = 1):
        if not (isinstance(n, int) and n >= 1):
            raise InputError("workers", f"must be a whole number >= 1, got {n!r}")
        self.n = n
        self._pool = None

    def map(self, fn, *iterables) -> list:
        """``[fn(*args) for args in zip(*iterables)]``, on the workers when there is more than one job."""
        jobs = list(zip(*iterables))
        if self.n <= 1 or len(jobs) <= 1:
            return [fn(*args) for args in jobs]
        if self._pool is None:
            self._pool = ProcessPoolExecutor(self.n, mp_context=mp.get_context("spawn"),
                                             initializer=_exit_with_parent, initargs=(os.getpid(),))
        return list(self._pool.map(fn, *zip(*jobs)))

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
