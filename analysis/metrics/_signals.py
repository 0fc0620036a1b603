"""Input checks and sub-sample interpolation shared by the metrics (times in s)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from .errors import MetricsError, MisalignedInputError, NonFiniteInputError


def time_axis(series: pd.Series, name: str) -> np.ndarray:
    """The time index of ``series`` as float64 seconds, checked strictly increasing."""
    if not isinstance(series, pd.Series):
        raise MetricsError(f"{name}: expected a pandas Series indexed by time (s), "
                           f"got {type(series).__name__}")
    if not pd.api.types.is_numeric_dtype(series.index.dtype):
        raise MisalignedInputError(f"{name}: index must be numeric time in s, "
                                   f"got {series.index.dtype}")
    t = np.asarray(series.index, dtype=np.float64)
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise MisalignedInputError(f"{name}: time index is not strictly increasing")
    return t


def unpack(**signals: pd.Series | None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Common time axis (s) and float64 values of ``signals``; None entries are skipped.

    The first signal defines the time axis; every other one must have the same index values.
    """
    named = {k: s for k, s in signals.items() if s is not None}
    first, *others = named
    t = time_axis(named[first], first)
    for name in others:
        _check_same_index(named[first], named[name], t, first, name)
    return t, {k: np.asarray(s.to_numpy(), dtype=np.float64) for k, s in named.items()}


def _check_same_index(a: pd.Series, b: pd.Series, t: np.ndarray, na: str, nb: str) -> None:
    if not isinstance(b, pd.Series):
        raise MetricsError(f"{nb}: expected a pandas Series indexed by time (s), "
                           f"got {type(b).__name__}")
    if a.index is b.index:
        return
    if len(b) != t.size or not np.array_equal(np.asarray(b.index, dtype=np.float64), t):
        raise MisalignedInputError(f"{nb} is not on the time index of {na} "
                                   f"({len(b)} vs {t.size} samples or different times)")


def require_finite(name: str, t: np.ndarray, x: np.ndarray, lo: int = 0,
                   hi: int | None = None) -> None:
    """Raise :class:`NonFiniteInputError` if ``x[lo:hi]`` holds NaN/±Inf, saying where."""
    tally = FiniteTally(name)
    tally.add(t[lo:hi], x[lo:hi], lo)
    tally.check()


class FiniteTally:
    """The non-finite samples of one signal, seen a window at a time: :meth:`check` raises
    what :func:`require_finite` would raise over all the windows together."""

    def __init__(self, name: str):
        self.name, self.count = name, 0
        self.first: tuple[float, int] | None = None  # (t in s, sample index)
        self.last: tuple[float, int] | None = None

    def add(self, t: np.ndarray, x: np.ndarray, offset: int) -> None:
        """Count the non-finite values of ``x`` (times ``t``, s; ``x[0]`` is sample
        ``offset`` of the run)."""
        if np.isfinite(x).all():
            return
        bad = np.flatnonzero(~np.isfinite(x))
        self.count += bad.size
        self.first = self.first or (float(t[bad[0]]), int(bad[0]) + offset)
        self.last = (float(t[bad[-1]]), int(bad[-1]) + offset)

    def check(self) -> None:
        """Raise :class:`NonFiniteInputError` if any value was non-finite."""
        if self.count:
            assert self.first is not None and self.last is not None
            raise NonFiniteInputError(
                f"{self.name}: {self.count} non-finite sample(s) (NaN/Inf) in the analysed "
                f"span, first at t={self.first[0]:.6f} s (sample {self.first[1]}), last at "
                f"t={self.last[0]:.6f} s (sample {self.last[1]})")


def crossing_time(t: np.ndarray, x: np.ndarray, i: np.ndarray,
                  level: np.ndarray | float) -> np.ndarray:
    """Times (s) where ``x`` crosses ``level`` between samples ``i − 1`` and ``i`` (linear)."""
    t0, t1, x0, x1 = t[i - 1], t[i], x[i - 1], x[i]
    return t0 + (level - x0) * (t1 - t0) / (x1 - x0)
