"""Velocity from sampled position, and reversals of a velocity signal (m/s, s)."""

from __future__ import annotations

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
    """
    sign = np.sign(v).astype(np.int8)
    nz = np.flatnonzero(sign)
    side = sign[nz]
    change = np.flatnonzero(side[1:] != side[:-1]) + 1
    if change.size == 0:
        return np.empty(0), np.empty(0, dtype=np.int64)
    i_new, i_old = nz[change], nz[change - 1]
    starts = np.flatnonzero(np.r_[True, np.diff(t[i_new]) >= min_spacing_s])
    ends = np.r_[starts[1:], change.size] - 1
    keep = starts[side[change[starts] - 1] != side[change[ends]]]
    return _zero_time(t, v, i_old[keep], i_new[keep]), side[change[keep]].astype(np.int64)


def _zero_time(t: np.ndarray, v: np.ndarray, i_old: np.ndarray,
               i_new: np.ndarray) -> np.ndarray:
    adjacent = i_new == i_old + 1
    v0, v1 = v[i_old], v[i_new]
    frac = np.where(adjacent, v0 / np.where(adjacent, v0 - v1, 1.0), 0.0)
    interp = t[i_old] + frac * (t[i_new] - t[i_old])
    return np.where(adjacent, interp, t[i_new - 1])
