"""Where a measured force record starts: the trigger offset and the force baseline.

Real exports start some time before the ramp, at a force offset. The start is found from
the record alone: the sensor noise from the second differences (robust to a trend:
white noise of standard deviation s gives differences of variance 6 s^2, estimated by the
scaled median absolute deviation); the rise is the first sample of three in a row above
the early baseline by max(8 s, 2 % of the peak above it); the start is the last sample
before it within 3 s of the baseline, and the baseline the median of the samples up to
there. The force below 3 s is lost to the noise, so the start is late by the time the
force takes to reach it (a fraction of a second on the paper's ramps; pass the start
explicitly where it is known).
"""
from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class Start:
    time: float          # s, on the record's clock
    baseline: float      # force offset before the start (0 where too few samples precede it)
    noise: float         # estimated standard deviation of the sensor noise
    index: int           # sample of the start


def noise_sd(F) -> float:
    """Standard deviation of white noise on a smooth signal, from the second differences."""
    F = np.asarray(F, float)
    if F.size < 4:
        return 0.0
    d2 = np.diff(F, 2)
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / np.sqrt(6.0))


def detect(t, F, k_noise: float = 8.0, fraction: float = 0.02, k_start: float = 3.0) -> Start:
    """The start of the loading in a record (t increasing); see the module docstring."""
    t = np.asarray(t, float)
    F = np.asarray(F, float)
    s = noise_sd(F)
    b0 = float(np.median(F[: max(5, F.size // 50)]))
    thr = b0 + max(k_noise * s, fraction * (float(np.max(F)) - b0))
    above = F > thr
    run = above[:-2] & above[1:-1] & above[2:] if F.size >= 3 else above
    rise = int(np.argmax(run)) if run.any() else 0
    quiet = np.flatnonzero(F[: rise + 1] <= b0 + k_start * s)
    j = int(quiet[-1]) if quiet.size else 0
    baseline = float(np.median(F[: j + 1])) if j + 1 >= 3 else 0.0
    return Start(float(t[j]), baseline, s, j)
