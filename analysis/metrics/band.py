"""Steady-state error band: statistics of e = x_m − x_ref (m) over the steady window."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ._signals import FiniteTally, unpack
from .errors import EmptyWindowError, MetricsError

DEFAULT_SETTLE_S = 2.0  # transient excluded after the first sample (docs/design.md section 4)


@dataclass(frozen=True, slots=True)
class ErrorBand:
    """Statistics of e = x_m − x_ref (m) over ``window`` (times of first and last sample, s)."""

    band: tuple[float, float]  # (min e, max e), m
    rms: float  # m
    mean: float  # m
    p1: float  # 1st percentile of e, m
    p99: float  # 99th percentile of e, m
    max_abs: float  # max |e|, m
    n_samples: int
    window: tuple[float, float]  # s


def window_slice(t: np.ndarray, settle_s: float,
                 window_s: tuple[float, float] | None) -> tuple[int, int]:
    """Sample range [lo, hi) of the closed window ``window_s`` (s), else t ≥ t[0] + settle_s."""
    if t.size == 0:
        raise EmptyWindowError("no samples at all")
    t0, t1 = window_s if window_s is not None else (t[0] + settle_s, np.inf)
    lo = int(np.searchsorted(t, t0, side="left"))
    hi = int(np.searchsorted(t, t1, side="right"))
    if hi <= lo:
        raise EmptyWindowError(f"no samples in the window [{t0:.6g}, {t1:.6g}] s "
                               f"(data span [{t[0]:.6g}, {t[-1]:.6g}] s)")
    return lo, hi


def error_band(x_m: pd.Series, x_ref: pd.Series, *, settle_s: float = DEFAULT_SETTLE_S,
               window_s: tuple[float, float] | None = None) -> ErrorBand:
    """Error band of the position ``x_m`` (m) against the reference ``x_ref`` (m).

    Both series are indexed by the same time (s). The window is the closed interval
    ``window_s`` (s) if given, else every sample with t ≥ t_first + ``settle_s``.
    Raises :class:`EmptyWindowError`, :class:`MisalignedInputError` or
    :class:`NonFiniteInputError` (NaN/Inf inside the window).
    """
    t, v = unpack(x_m=x_m, x_ref=x_ref)
    lo, hi = window_slice(t, settle_s, window_s)
    stream = ErrorBandStream(settle_s=0.0, n_max=hi - lo)  # the window is cut already
    stream.add(t[lo:hi], v["x_m"][lo:hi], v["x_ref"][lo:hi])
    return stream.result()


class ErrorBandStream:
    """:func:`error_band` (the window t ≥ t_first + ``settle_s``) over a run given a window of
    samples at a time, with bounded state.

    Sums, extremes and counts are carried; the 1st and 99th percentiles are exact (numpy's
    linear method) from the ⌊0.01·n_max⌋ + 3 smallest and largest errors seen, where
    ``n_max`` bounds the number of samples in the window (an archive's summary gives it).
    Without ``n_max`` every error is kept (exact, memory linear in the run's length). Sums
    over windows differ from one sum over the run in the last bits only (RMS, mean)."""

    def __init__(self, *, settle_s: float = DEFAULT_SETTLE_S, n_max: int | None = None):
        self.settle_s = settle_s
        self.keep = None if n_max is None else int(0.01 * max(n_max, 0)) + 3
        self.t0: float | None = None
        self.n, self.total, self.squares = 0, 0.0, 0.0
        self.lo, self.hi = np.empty(0), np.empty(0)  # the smallest / largest errors kept
        self.window: list[float] = []
        self.finite = {name: FiniteTally(name) for name in ("x_m", "x_ref")}

    def add(self, t: np.ndarray, x_m: np.ndarray, x_ref: np.ndarray) -> None:
        """One window: times ``t`` (s, increasing, after the previous window's), position
        and reference (m)."""
        if t.size == 0:
            return
        if self.t0 is None:
            self.t0 = float(t[0])
        i = int(np.searchsorted(t, self.t0 + self.settle_s, side="left"))
        t, x_m, x_ref = t[i:], x_m[i:], x_ref[i:]
        if t.size == 0:
            return
        for name, x in (("x_m", x_m), ("x_ref", x_ref)):
            self.finite[name].add(t, x, self.n)
        e = x_m - x_ref
        self.n += e.size
        self.total += float(e.sum())
        self.squares += float(np.dot(e, e))
        self.lo, self.hi = self._tail(self.lo, e), -self._tail(-self.hi, -e)
        self.window = [self.window[0] if self.window else float(t[0]), float(t[-1])]

    def _tail(self, kept: np.ndarray, e: np.ndarray) -> np.ndarray:
        both = np.concatenate((kept, e))
        if self.keep is None or both.size <= self.keep:
            return both
        return np.partition(both, self.keep - 1)[:self.keep]

    def result(self) -> ErrorBand:
        """The band over every window so far; :class:`EmptyWindowError` if no sample was
        in the window, :class:`NonFiniteInputError` if one was NaN/Inf."""
        if self.n == 0:
            raise EmptyWindowError("no samples at all" if self.t0 is None else
                                   f"no samples in the window [{self.t0 + self.settle_s:.6g}, "
                                   "inf] s")
        for tally in self.finite.values():
            tally.check()
        p1, p99 = self._percentile(self.lo, 1.0), self._percentile(-self.hi, 99.0, True)
        e_min, e_max = float(self.lo.min()), float(self.hi.max())
        return ErrorBand(band=(e_min, e_max), rms=float(np.sqrt(self.squares / self.n)),
                         mean=self.total / self.n, p1=p1, p99=p99, max_abs=max(-e_min, e_max),
                         n_samples=self.n, window=(self.window[0], self.window[1]))

    def _percentile(self, kept: np.ndarray, q: float, from_top: bool = False) -> float:
        """numpy's linear percentile ``q`` of the n errors from the smallest (or, negated,
        the largest) of them: the same arithmetic, on the two order statistics it needs."""
        h = float(np.true_divide(q, 100)) * (self.n - 1)
        below = int(np.floor(h))
        gamma = h - below
        ranks = (below, min(below + 1, self.n - 1))
        ordered = np.sort(kept)
        if self.n - ranks[0] > ordered.size and ranks[1] >= ordered.size:
            raise MetricsError(f"error band: {self.n} samples, more than n_max allows")
        a, b = (ordered[r] if not from_top else -ordered[self.n - 1 - r] for r in ranks)
        diff = b - a
        return float(b - diff * (1 - gamma) if gamma >= 0.5 else a + diff * gamma)
