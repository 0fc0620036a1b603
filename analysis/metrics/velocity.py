"""Velocity from sampled position, and reversals of a velocity signal (m/s, s)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ._signals import require_finite, unpack

DEFAULT_SMOOTHING_S = 0.02


def estimate_velocity(x_m: pd.Series, *, smoothing_s: float = DEFAULT_SMOOTHING_S) -> pd.Series:
    """Zero-phase velocity estimate (m/s) of the position ``x_m`` (m, indexed by time in s).

    Local least-squares slope (Savitzky–Golay, order 1, deriv 1) over the odd number of
    samples nearest ``smoothing_s`` (at least 3), on the median sample period: no delay, and
    a velocity step is halved exactly at its instant. Sample gaps distort it locally.
    """
    t, v = unpack(x_m=x_m)
    x = v["x_m"]
    require_finite("x_m", t, x)
    return pd.Series(smoothed_slope(t, x, smoothing_s), index=x_m.index, name="v_hat_m_s")


def smoothed_slope(t: np.ndarray, x: np.ndarray, smoothing_s: float) -> np.ndarray:
    """The estimate of :func:`estimate_velocity` (m/s) on plain arrays (t in s, x in m)."""
    if x.size < 3:
        return np.gradient(x, t) if x.size > 1 else np.zeros_like(x)
    dt = float(np.median(np.diff(t)))
    n = max(3, int(round(smoothing_s / dt)) | 1)
    n = min(n, x.size if x.size % 2 else x.size - 1)
    from scipy.signal import savgol_filter  # here: scipy.signal takes ~1.5 s to import
    return savgol_filter(x, n, polyorder=1, deriv=1, delta=dt, mode="interp")


def reversals(t: np.ndarray, v: np.ndarray,
              min_spacing_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and new directions (±1) of the sign changes of the velocity ``v``.

    Zero samples carry no sign. Sign changes closer than ``min_spacing_s`` to the previous one
    are merged into one cluster, a reversal only if the sign after it differs from the sign
    before it; its time is that of the cluster's first change: the zero crossing of ``v``
    interpolated between samples, or the last zero sample if ``v`` is exactly zero between.
    (:class:`SignChanges` on a single window.)
    """
    changes = SignChanges(min_spacing_s)
    clusters = changes.add(t, v)
    changes.close()
    kept = [c for c in clusters if c.is_reversal]
    return (np.array([c.t_s for c in kept], dtype=np.float64),
            np.array([c.direction for c in kept], dtype=np.int64))


@dataclass(slots=True)
class SignCluster:
    """Sign changes of a velocity, each closer than the minimum spacing to the one before.

    A reversal to ``direction`` (±1, the sign after its first change) at ``t_s`` (s, the zero
    crossing of its first change) if ``n_changes`` is odd. ``closed`` once a later change far
    enough away (or the end of the data) ended it; until then more changes may join.
    """

    t_s: float
    direction: int
    n_changes: int
    closed: bool = False

    @property
    def is_reversal(self) -> bool:
        """The sign after the cluster differs from the sign before it."""
        return self.n_changes % 2 == 1


class SignChanges:
    """The clusters of :func:`reversals`, given the velocity a window at a time.

    Carried between windows: the last sample's time, the last non-zero sample, the open
    (last) cluster and the time of its last change; nothing grows with the samples.
    """

    def __init__(self, min_spacing_s: float):
        self.min_spacing_s = min_spacing_s
        self._n = 0  # samples so far
        self._t_prev = np.nan  # time (s) of the last sample
        self._last_nz: tuple[int, float, float, int] | None = None  # (sample, t, v, sign)
        self._open: SignCluster | None = None
        self._t_change = -np.inf  # time (s) of the last change (its first sample of new sign)

    def add(self, t: np.ndarray, v: np.ndarray) -> list[SignCluster]:
        """The clusters starting in this window of times ``t`` (s, continuing the previous
        window's) and velocities ``v`` (m/s), in time order; the last may still be open."""
        if t.size == 0:
            return []
        t_new, t_rev, side = self._changes(t, v)
        if t_new.size == 0:
            return []
        starts = np.flatnonzero(np.diff(t_new, prepend=self._t_change) >= self.min_spacing_s)
        if self._open is not None:  # the changes before the first start continue it
            self._open.n_changes += int(starts[0]) if starts.size else t_new.size
            self._open.closed = bool(starts.size)
        counts = np.diff(starts, append=t_new.size)
        new = [SignCluster(float(t_rev[s]), int(side[s]), int(c))
               for s, c in zip(starts, counts)]
        for cluster in new[:-1]:
            cluster.closed = True
        self._open = new[-1] if new else self._open
        self._t_change = float(t_new[-1])
        return new

    def close(self) -> None:
        """End of the data: the open cluster is complete."""
        if self._open is not None:
            self._open.closed = True
        self._open, self._t_change = None, -np.inf

    def _changes(self, t: np.ndarray,
                 v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(time of the first sample of the new sign (s), zero-crossing time (s), new sign)
        of each sign change completed in this window."""
        sign = np.sign(v).astype(np.int8)
        nz = np.flatnonzero(sign)
        at, tt, vv, side = nz + self._n, t[nz], v[nz], sign[nz]
        if self._last_nz is not None:
            at, tt, vv, side = (np.concatenate(([x0], x), dtype=x.dtype)
                                for x0, x in zip(self._last_nz, (at, tt, vv, side)))
        if nz.size:
            self._last_nz = (int(at[-1]), float(tt[-1]), float(vv[-1]), int(side[-1]))
        new = np.flatnonzero(side[1:] != side[:-1]) + 1
        old = new - 1
        before = at[new] - 1 - self._n  # index in t of the sample before each new, −1: t_prev
        t_before = np.where(before >= 0, t[np.maximum(before, 0)], self._t_prev)
        t_rev = _zero_time(tt[old], vv[old], tt[new], vv[new], at[new] == at[old] + 1, t_before)
        self._n += t.size
        self._t_prev = float(t[-1])
        return tt[new], t_rev, side[new]


def _zero_time(t0: np.ndarray, v0: np.ndarray, t1: np.ndarray, v1: np.ndarray,
               adjacent: np.ndarray, t_before: np.ndarray) -> np.ndarray:
    """Zero crossing (s) between the non-zero samples (t0, v0) and (t1, v1) of opposite
    signs: interpolated if ``adjacent``, else ``t_before`` (the last zero sample)."""
    frac = np.where(adjacent, v0 / np.where(adjacent, v0 - v1, 1.0), 0.0)
    interp = t0 + frac * (t1 - t0)
    return np.where(adjacent, interp, t_before)
