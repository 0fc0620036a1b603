"""Dead-zone lag: how long the position trails the reference out of the band |x| ≤ d (s)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ._signals import FiniteTally, crossing_time, unpack
from .errors import MetricsError


@dataclass(frozen=True, slots=True)
class Passage:
    """One passage of the reference through the dead band.

    ``direction`` is +1 for a passage from x < −d to x > +d, −1 the other way. ``lag_s`` is
    ``t_pos_exit_s − t_ref_exit_s`` (negative if the position led); both are NaN and
    ``completed`` is False if the position did not leave on the far side before the
    reference's next passage (or the end of the data).
    """

    t_ref_exit_s: float
    direction: int
    t_pos_exit_s: float
    lag_s: float
    completed: bool


@dataclass(frozen=True, slots=True)
class DeadZoneLag:
    """All passages in time order, and the largest lag of the completed ones (s, NaN if none)."""

    passages: tuple[Passage, ...]
    max_lag_s: float

    @property
    def n_incomplete(self) -> int:
        """Passages the position did not complete."""
        return sum(not p.completed for p in self.passages)


class BandExits:
    """Exits of one signal from |x| ≤ d, found a window at a time: the times (s, interpolated)
    and directions (±1) at which ``x`` leaves the band on the side opposite to the side it was
    last outside on (re-entering and returning to the same side is no exit). With
    ``from_start``, a signal that starts inside the band also exits when it first leaves it.
    Carried between windows: the last sample and the side last outside on."""

    def __init__(self, d: float, from_start: bool = False):
        self.d, self.from_start = d, from_start
        self.side = 0  # last side outside (±1), 0 before the first
        self.prev: tuple[float, float] | None = None  # last sample (t, x)
        self.times: list[np.ndarray] = []
        self.directions: list[np.ndarray] = []

    def add(self, t: np.ndarray, x: np.ndarray) -> None:
        """One window of times (s) and values (m)."""
        if t.size == 0:
            return
        first = 0 if self.prev is None else 1  # index of this window's first sample
        if self.prev is not None:
            t, x = np.r_[self.prev[0], t], np.r_[self.prev[1], x]
        self.prev = (float(t[-1]), float(x[-1]))
        zone = (x > self.d).astype(np.int8) - (x < -self.d).astype(np.int8)
        outside = np.flatnonzero(zone[first:]) + first
        if outside.size == 0:
            return
        side = zone[outside]
        before = np.r_[self.side if self.side else side[0], side[:-1]]
        change = side != before
        if self.side == 0 and self.from_start and (first or outside[0] > 0):
            change[0] = True
        self.side = int(side[-1])
        i = outside[change]
        direction = side[change].astype(np.int64)
        self.times.append(crossing_time(t, x, i, direction * self.d))
        self.directions.append(direction)

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """(exit times (s), directions (±1)) of every window so far."""
        return (np.concatenate([np.empty(0), *self.times]),
                np.concatenate([np.empty(0, np.int64), *self.directions]))


class DeadZoneStream:
    """:func:`dead_zone_lag` of a run given a window at a time; carries the band exits
    found so far (a few per reference period) and each signal's last sample."""

    def __init__(self, *, dead_band_m: float):
        if not dead_band_m >= 0:
            raise MetricsError(f"dead_band_m must be ≥ 0 m, got {dead_band_m!r}")
        self.ref = BandExits(dead_band_m)
        self.pos = BandExits(dead_band_m, from_start=True)
        self.finite = {name: FiniteTally(name) for name in ("x_ref", "x_m")}
        self.n = 0

    def add(self, t: np.ndarray, x_ref: np.ndarray, x_m: np.ndarray) -> None:
        """One window: times (s), reference and position (m)."""
        for name, x in (("x_ref", x_ref), ("x_m", x_m)):
            self.finite[name].add(t, x, self.n)
        self.n += t.size
        self.ref.add(t, x_ref)
        self.pos.add(t, x_m)

    def result(self) -> DeadZoneLag:
        """The passages of every window so far (:class:`NonFiniteInputError` if a sample
        was NaN/Inf)."""
        for tally in self.finite.values():
            tally.check()
        t_ref, dir_ref = self.ref.result()
        t_pos, dir_pos = self.pos.result()
        lo = np.r_[-np.inf, t_ref[:-1]]
        hi = np.r_[t_ref[1:], np.inf]
        t_exit = np.full(t_ref.size, np.nan)
        for direction in (1, -1):
            sel = dir_ref == direction
            t_exit[sel] = _first_in(t_pos[dir_pos == direction], lo[sel], hi[sel])
        return _result(t_ref, dir_ref, t_exit)


def dead_zone_lag(x_ref: pd.Series, x_m: pd.Series, *, dead_band_m: float) -> DeadZoneLag:
    """Lag (s) between reference and position leaving the dead band |x| ≤ ``dead_band_m`` (m).

    ``x_ref`` and ``x_m`` (m) share one time index (s) and must be finite. For each passage
    of the reference, the position's exit is its first exit on the same far side after the
    reference's previous passage and before its next one; crossing times are interpolated
    linearly between samples.
    """
    stream = DeadZoneStream(dead_band_m=dead_band_m)
    t, v = unpack(x_ref=x_ref, x_m=x_m)
    stream.add(t, v["x_ref"], v["x_m"])
    return stream.result()


def _first_in(times: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """For each (lo, hi), the first of the sorted ``times`` in (lo, hi), else NaN."""
    j = np.searchsorted(times, lo, side="right")
    found = np.append(times, np.inf)[j]
    return np.where(found < hi, found, np.nan)


def _result(t_ref: np.ndarray, dir_ref: np.ndarray, t_exit: np.ndarray) -> DeadZoneLag:
    lag = t_exit - t_ref
    passages = tuple(Passage(float(tr), int(dr), float(te), float(lg), bool(np.isfinite(lg)))
                     for tr, dr, te, lg in zip(t_ref, dir_ref, t_exit, lag))
    done = lag[np.isfinite(lag)]
    return DeadZoneLag(passages, float(done.max()) if done.size else float("nan"))
