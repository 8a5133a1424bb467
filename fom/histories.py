"""A class of loading histories: random piecewise-linear delta(t) (issue 49).

A history of the class starts undeformed and has 1 to ``ramps_max`` *ramps*, each from the
previous level to a new level delta_k at a constant approach rate (um/s of the total
approach u = delta D, as the paper's protocols state their rates), each followed by a hold
of 0 to ``hold_max`` s; delta stays in [0, ``delta_max``] and the whole history lasts at
most ``duration_max`` s. With ``unloading`` a ramp may go down (to 0 at the least),
else every level is above the one before.

The class holds the paper's two protocols over the reference box (relaxation: one ramp at
5.25 um/s to 0.6 and a 300 s hold; cyclic: up and down at 0.2 um/s, 924 s at D = 154 um).

:meth:`HistoryClass.draw` samples one history from a seeded generator (levels uniform,
each change at least ``min_change``; rates log-uniform; a hold is 0 s with probability
``p_no_hold``, else log-uniform in [1 s, ``hold_max``]; a draw over ``duration_max`` is
drawn again). :meth:`HistoryClass.outside` lists what puts a given protocol outside the
class, so a model trained on it can refuse the rest by name.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from oomech.errors import InputError
from oomech.fom.protocol import Protocol

#: relative slack of the class checks (rates and durations computed from breakpoints)
SLACK = 1e-6


@dataclasses.dataclass(frozen=True)
class HistoryClass:
    ramps_max: int = 4
    rate_min: float = 0.05            # um/s
    rate_max: float = 10.0            # um/s
    hold_max: float = 300.0           # s
    delta_max: float = 0.65
    duration_max: float = 1000.0      # s
    unloading: bool = True
    min_change: float = 0.02          # smallest level change of a drawn ramp
    p_no_hold: float = 0.25           # share of drawn ramps followed directly by the next
    #: the largest diameter drawn for (um): a draw over duration_max at D_max is drawn again,
    #: so one draw (levels, rates, holds) is the same, and inside the class, at every D <= D_max
    D_max: float = 160.0

    def __post_init__(self):
        checks = (("ramps_max", 1 <= self.ramps_max <= 100, "an integer in [1, 100]"),
                  ("rate_min", 0.0 < self.rate_min, "> 0 um/s"),
                  ("rate_max", self.rate_min <= self.rate_max <= 1e4, "in [rate_min, 1e4] um/s"),
                  ("hold_max", 1.0 <= self.hold_max <= 1e5, "in [1, 1e5] s"),
                  ("delta_max", 0.0 < self.delta_max < 1.0, "in (0, 1)"),
                  ("duration_max", 0.0 < self.duration_max <= 1e6, "in (0, 1e6] s"),
                  ("min_change", 0.0 < self.min_change < self.delta_max, "in (0, delta_max)"),
                  ("p_no_hold", 0.0 <= self.p_no_hold <= 1.0, "in [0, 1]"),
                  ("D_max", 10.0 <= self.D_max <= 1000.0, "in [10, 1000] um"))
        for name, ok, allowed in checks:
            if not ok:
                raise InputError(f"histories.{name}", f"must be {allowed}, got {getattr(self, name)!r}")

    def draw(self, rng: np.random.Generator, D: float, max_tries: int = 10000) -> Protocol:
        """One history for a specimen of diameter ``D`` (um, at most ``D_max``). Its levels,
        rates and holds are the same for any such D (drawn again while the history would last
        longer than ``duration_max`` at ``D_max``); D only turns the rates into times."""
        if not 0.0 < D <= self.D_max:
            raise InputError("D", f"the history class draws for diameters in (0, D_max = {self.D_max:g}] um, got {D!r}")
        for _ in range(max_tries):
            n = int(rng.integers(1, self.ramps_max + 1))
            t, d, longest = [0.0], [0.0], 0.0
            for k in range(n):
                prev = d[-1]
                low = 0.0 if (self.unloading and k > 0) else prev
                level = prev
                while abs(level - prev) < self.min_change:
                    level = float(rng.uniform(low, self.delta_max))
                rate = float(np.exp(rng.uniform(np.log(self.rate_min), np.log(self.rate_max))))
                hold = 0.0 if rng.random() < self.p_no_hold else float(np.exp(rng.uniform(0.0, np.log(self.hold_max))))
                t.append(t[-1] + abs(level - prev) * D / rate)
                d.append(level)
                longest += abs(level - prev) * self.D_max / rate + hold
                if hold > 0.0:
                    t.append(t[-1] + hold)
                    d.append(level)
            if longest <= self.duration_max:
                return Protocol("history", np.array(t), np.array(d))
        raise RuntimeError(f"no history within {self.duration_max:g} s in {max_tries} draws; widen the class")

    def outside(self, protocol: Protocol, D: float) -> list[str]:
        """What puts ``protocol`` (for diameter ``D``, um) outside the class: one sentence
        a breach, empty when it is inside."""
        t, d = np.asarray(protocol.times, float), np.asarray(protocol.delta, float)
        out = []
        if t[-1] > self.duration_max * (1 + SLACK):
            out.append(f"lasts {t[-1]:.6g} s, more than duration_max = {self.duration_max:g} s")
        if d.max() > self.delta_max * (1 + SLACK):
            out.append(f"reaches delta = {d.max():.4g}, above delta_max = {self.delta_max:g}")
        ramps, hold = 0, 0.0
        direction = 0.0
        for i in range(t.size - 1):
            dt, dd = t[i + 1] - t[i], d[i + 1] - d[i]
            if dd == 0.0:
                hold += dt
                if hold > self.hold_max * (1 + SLACK):
                    out.append(f"holds {hold:.6g} s from t = {t[i + 1] - hold:.6g} s, longer than hold_max = "
                               f"{self.hold_max:g} s")
                    hold = -np.inf               # said once per hold
                continue
            rate = abs(dd) * D / dt
            new_ramp = hold != 0.0 or np.sign(dd) != direction or i == 0 or not np.isclose(
                rate, abs(d[i] - d[i - 1]) * D / (t[i] - t[i - 1]), rtol=SLACK)
            hold, direction = 0.0, float(np.sign(dd))
            ramps += bool(new_ramp)
            if not self.rate_min * (1 - SLACK) <= rate <= self.rate_max * (1 + SLACK):
                out.append(f"ramps at {rate:.4g} um/s from t = {t[i]:.6g} s, outside [{self.rate_min:g}, "
                           f"{self.rate_max:g}] um/s")
            if dd < 0.0 and not self.unloading:
                out.append(f"unloads from t = {t[i]:.6g} s; the class has no unloading")
        if ramps > self.ramps_max:
            out.append(f"has {ramps} ramps, more than ramps_max = {self.ramps_max}")
        return out

    def check(self, protocol: Protocol, D: float, where: str = "protocol") -> Protocol:
        """``protocol`` if it is inside the class, else InputError naming every breach."""
        why = self.outside(protocol, D)
        if why:
            raise InputError(where, "outside the history class: " + "; ".join(why))
        return protocol
