"""Reversal dwell: how long the spool stays stuck after the reference reverses (s)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ._signals import crossing_time, require_finite, unpack
from .errors import MetricsError
from .velocity import DEFAULT_SMOOTHING_S, smoothed_slope, reversals

DEFAULT_MIN_SPACING_S = 0.05


@dataclass(frozen=True, slots=True)
class Reversal:
    """One reversal of the reference velocity, ``direction`` the new sign (±1).

    The spool is stuck from ``t_stop_s`` (|v̂| fell below the threshold) to ``t_move_s`` (v̂
    reached the threshold in the new direction). The reference itself needs until
    ``t_ref_move_s`` to reach the threshold speed again, so only the time beyond it counts:
    ``dwell_s = t_move_s − max(t_stop_s, t_ref_move_s)``, ≥ 0 (a spool that follows the
    reference exactly has no dwell, whatever the threshold). NaN (``completed`` False) if the
    spool did not move in the new direction before the next reversal or the end of the data.
    """

    t_reversal_s: float
    direction: int
    t_ref_move_s: float
    t_stop_s: float
    t_move_s: float
    dwell_s: float
    completed: bool


@dataclass(frozen=True, slots=True)
class ReversalDwell:
    """All reversals in time order, and the largest completed dwell (s, NaN if none)."""

    reversals: tuple[Reversal, ...]
    max_dwell_s: float

    @property
    def n_incomplete(self) -> int:
        """Reversals after which the spool never moved in the new direction."""
        return sum(not r.completed for r in self.reversals)


def reversal_dwell(x_ref: pd.Series, *, threshold_m_s: float, v_hat: pd.Series | None = None,
                   x_m: pd.Series | None = None, v_ref: pd.Series | None = None,
                   min_spacing_s: float = DEFAULT_MIN_SPACING_S,
                   smoothing_s: float = DEFAULT_SMOOTHING_S) -> ReversalDwell:
    """Dwell (s) of the spool at each reversal of the reference ``x_ref`` (m).

    Reversals are sign changes of ``v_ref`` (m/s) if given, else of ``np.gradient(x_ref, t)``,
    merged within ``min_spacing_s`` (s). The spool velocity is ``v_hat`` (m/s) if given, else
    :func:`estimate_velocity` of ``x_m`` (m) with ``smoothing_s``. Stuck means
    |v̂| < ``threshold_m_s``. All series share one time index (s) and must be finite.
    """
    if not threshold_m_s > 0:
        raise MetricsError(f"threshold_m_s must be > 0 m/s, got {threshold_m_s!r}")
    if v_hat is None and x_m is None:
        raise MetricsError("reversal_dwell needs v_hat or x_m")
    t, s = unpack(x_ref=x_ref, v_ref=v_ref, v_hat=v_hat, x_m=None if v_hat is not None else x_m)
    for name, x in s.items():
        require_finite(name, t, x)
    if t.size < 2:
        return ReversalDwell((), float("nan"))
    vr = s["v_ref"] if v_ref is not None else np.gradient(s["x_ref"], t)
    vh = s["v_hat"] if v_hat is not None else smoothed_slope(t, s["x_m"], smoothing_s)
    t_rev, direction = reversals(t, vr, min_spacing_s)
    return _dwells(t, vh, vr, threshold_m_s, t_rev, direction)


def _move_times(t: np.ndarray, v: np.ndarray, thr: float, t_rev: np.ndarray,
                direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sample index, time) at which ``v`` first reaches ±thr in the new direction after
    each reversal, before the next one; −1 / NaN where it does not."""
    i_rev = np.searchsorted(t, t_rev, side="left")
    i_move = np.full(t_rev.size, -1)
    for d in (1, -1):
        sel = direction == d
        i_move[sel] = _first_moving(v, d * thr, i_rev[sel])
    ok = i_move >= 0
    t_move = np.full(t_rev.size, np.nan)
    t_move[ok] = _onset_time(t, v, direction[ok] * thr, i_move[ok])
    t_move[~(t_move < np.r_[t_rev[1:], np.inf])] = np.nan
    return i_move, t_move


def _dwells(t: np.ndarray, vh: np.ndarray, vr: np.ndarray, thr: float, t_rev: np.ndarray,
            direction: np.ndarray) -> ReversalDwell:
    i_move, t_move = _move_times(t, vh, thr, t_rev, direction)
    t_ref_move = np.fmax(_move_times(t, vr, thr, t_rev, direction)[1], t_rev)
    ok = np.isfinite(t_move)
    t_stop = np.full(t_rev.size, np.nan)
    t_stop[ok] = _stop_time(t, vh, thr, i_move[ok], t_move[ok], direction[ok])
    dwell = np.maximum(t_move - np.maximum(t_stop, t_ref_move), 0.0)
    out = tuple(Reversal(float(a), int(b), float(r), float(c), float(m), float(w),
                         bool(np.isfinite(w)))
                for a, b, r, c, m, w in zip(t_rev, direction, t_ref_move, t_stop, t_move, dwell))
    done = dwell[np.isfinite(dwell)]
    return ReversalDwell(out, float(done.max()) if done.size else float("nan"))


def _first_moving(vh: np.ndarray, level: float, i_rev: np.ndarray) -> np.ndarray:
    """First sample at/after each ``i_rev`` where v̂ reaches ``level`` (its sign the
    direction), or −1."""
    moving = np.flatnonzero(vh >= level if level > 0 else vh <= level)
    j = np.searchsorted(moving, i_rev, side="left")
    return np.append(moving, -1)[j]


def _onset_time(t: np.ndarray, vh: np.ndarray, level: np.ndarray,
                i: np.ndarray) -> np.ndarray:
    """Time (s) v̂ reached ``level`` just before sample ``i`` (t[i] if it already had)."""
    prev = np.maximum(i - 1, 0)
    below = (i > 0) & (np.sign(level) * vh[prev] < np.abs(level))
    out = t[i].astype(np.float64)
    out[below] = crossing_time(t, vh, i[below], level[below])
    return out


def _stop_time(t: np.ndarray, vh: np.ndarray, thr: float, i_move: np.ndarray,
               t_move: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Time (s) |v̂| last fell below ``thr`` before sample ``i_move``; t[0] if it never was
    above, ``t_move`` if it never fell below (still moving in the new direction)."""
    moving = np.flatnonzero(np.abs(vh) >= thr)
    k = np.append(moving, -1)[np.searchsorted(moving, i_move, side="left") - 1]
    out = np.where(k >= 0, t_move, t[0])
    fell = (k >= 0) & ((k + 1 < i_move) | (np.sign(vh[k]) != direction))
    kf = k[fell]
    out[fell] = crossing_time(t, vh, kf + 1, np.sign(vh[kf]) * thr)
    return out
