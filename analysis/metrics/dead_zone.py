"""Dead-zone lag: how long the position trails the reference out of the band |x| ≤ d (s)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ._signals import crossing_time, require_finite, unpack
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


def band_exits(t: np.ndarray, x: np.ndarray, d: float,
               from_start: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Times (s, interpolated) and directions (±1) at which ``x`` leaves |x| ≤ d on the side
    opposite to the side it was last outside on.

    Re-entering the band and returning to the same side is no exit. With ``from_start``, a
    signal that starts inside the band also exits when it first leaves it.
    """
    zone = (x > d).astype(np.int8) - (x < -d).astype(np.int8)
    outside = np.flatnonzero(zone)
    if outside.size == 0:
        return np.empty(0), np.empty(0, dtype=np.int64)
    side = zone[outside]
    change = np.flatnonzero(side[1:] != side[:-1]) + 1
    if from_start and outside[0] > 0:
        change = np.r_[0, change]
    i = outside[change]
    direction = side[change].astype(np.int64)
    return crossing_time(t, x, i, direction * d), direction


def dead_zone_lag(x_ref: pd.Series, x_m: pd.Series, *, dead_band_m: float) -> DeadZoneLag:
    """Lag (s) between reference and position leaving the dead band |x| ≤ ``dead_band_m`` (m).

    ``x_ref`` and ``x_m`` (m) share one time index (s) and must be finite. For each passage
    of the reference, the position's exit is its first exit on the same far side after the
    reference's previous passage and before its next one; crossing times are interpolated
    linearly between samples.
    """
    if not dead_band_m >= 0:
        raise MetricsError(f"dead_band_m must be ≥ 0 m, got {dead_band_m!r}")
    t, v = unpack(x_ref=x_ref, x_m=x_m)
    for name, x in v.items():
        require_finite(name, t, x)
    t_ref, dir_ref = band_exits(t, v["x_ref"], dead_band_m)
    t_pos, dir_pos = band_exits(t, v["x_m"], dead_band_m, from_start=True)
    lo = np.r_[-np.inf, t_ref[:-1]]
    hi = np.r_[t_ref[1:], np.inf]
    t_exit = np.full(t_ref.size, np.nan)
    for direction in (1, -1):
        sel = dir_ref == direction
        t_exit[sel] = _first_in(t_pos[dir_pos == direction], lo[sel], hi[sel])
    return _result(t_ref, dir_ref, t_exit)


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
