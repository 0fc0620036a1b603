"""Sliding quality: what max |e| hides (chatter, reverse motion, velocity error).

Computed over the **sliding samples**: after the settling window, where the reference moves
faster than ``v_min_m_s`` and is outside the centre band |x_ref| ≤ ``centre_band_m`` (the
crossing of the centre is judged by the dead-zone lag instead):

* ``sliding_velocity_error_rms_m_s``: RMS of v − v_ref;
* ``reverse_motion_share``: share of the sliding samples whose velocity opposes the reference;
* ``chatter_freq_hz`` / ``chatter_amplitude_m``: the dominant line above ``chatter_min_hz`` of
  the position error's spectrum weighted by f² (that is, of the velocity error: a slip's broad
  low-frequency content does not mask a limit cycle), by Welch over the contiguous sliding
  stretches (Hann window), and the position error's sinusoidal amplitude at that line;
  ``chatter_rms_m`` is the position error's RMS above ``chatter_min_hz``;
* ``current_ripple_a``: the RMS of the pilot current above ``chatter_min_hz`` (same method).

A spool that slides smoothly has a velocity error well below its speed, no reverse motion and no
spectral line above a few Hz; one in a limit cycle (stick-slip at the loop's own frequency) has
a third of its samples moving backwards and a line at tens to hundreds of Hz.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ._signals import require_finite, unpack
from .band import window_slice

DEFAULT_V_MIN_M_S = 1e-3  # sliding: |v_ref| above this (m/s)
DEFAULT_CHATTER_MIN_HZ = 20.0  # chatter: spectral content above this (Hz)
SEGMENT_S = 0.25  # Welch segment length (s): 4 Hz resolution


@dataclass(frozen=True, slots=True)
class Sliding:
    """Sliding quality of one run (SI units); NaN where there is nothing to measure."""

    n_samples: int  # sliding samples
    velocity_error_rms_m_s: float
    reverse_motion_share: float  # 0..1
    chatter_freq_hz: float
    chatter_amplitude_m: float
    chatter_rms_m: float
    current_ripple_a: float


def sliding_mask(t: np.ndarray, x_ref: np.ndarray, v_ref: np.ndarray, *, settle_s: float,
                 v_min_m_s: float, centre_band_m: float) -> np.ndarray:
    """Boolean mask of the sliding samples (see the module docstring)."""
    lo, _ = window_slice(t, settle_s, None)
    mask = (np.abs(v_ref) > v_min_m_s) & (np.abs(x_ref) > centre_band_m)
    mask[:lo] = False
    return mask


def sliding_quality(x_ref: pd.Series, v_ref: pd.Series, x_m: pd.Series, v_m: pd.Series, *,
                    current_a: pd.Series | None = None, centre_band_m: float,
                    settle_s: float, v_min_m_s: float = DEFAULT_V_MIN_M_S,
                    chatter_min_hz: float = DEFAULT_CHATTER_MIN_HZ) -> Sliding:
    """Sliding quality of the position ``x_m`` (m) and velocity ``v_m`` (m/s) against the
    reference; ``current_a`` (A) adds the current ripple. All series share one time index (s)."""
    t, s = unpack(x_ref=x_ref, v_ref=v_ref, x_m=x_m, v_m=v_m, current_a=current_a)
    mask = sliding_mask(t, s["x_ref"], s["v_ref"], settle_s=settle_s, v_min_m_s=v_min_m_s,
                        centre_band_m=centre_band_m)
    for name, values in s.items():
        require_finite(name, t[mask], values[mask])
    n = int(mask.sum())
    if n == 0:
        nan = float("nan")
        return Sliding(0, nan, nan, nan, nan, nan, nan)
    dv = s["v_m"][mask] - s["v_ref"][mask]
    reverse = np.sign(s["v_m"][mask]) == -np.sign(s["v_ref"][mask])
    period = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    freq, amp, rms = _dominant_line(s["x_m"] - s["x_ref"], mask, period, chatter_min_hz)
    ripple = (_dominant_line(s["current_a"], mask, period, chatter_min_hz)[2]
              if "current_a" in s else float("nan"))
    return Sliding(n, float(np.sqrt(np.mean(dv * dv))), float(reverse.mean()), freq, amp, rms,
                   ripple)


def _stretches(mask: np.ndarray, length: int) -> list[slice]:
    """Non-overlapping windows of ``length`` samples inside the contiguous True runs of mask."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    out = []
    for start, stop in zip(edges[::2], edges[1::2]):
        out += [slice(i, i + length) for i in range(start, stop - length + 1, length)]
    return out


def _dominant_line(x: np.ndarray, mask: np.ndarray, period_s: float,
                   min_hz: float) -> tuple[float, float, float]:
    """(frequency (Hz) of the largest f²-weighted line, x's sinusoidal amplitude there, x's RMS
    above min_hz) over the sliding stretches (Welch: Hann window, each segment's trend removed)."""
    n = max(int(round(SEGMENT_S / period_s)), 8)
    segments = _stretches(mask, n)
    if not segments:
        return float("nan"), float("nan"), float("nan")
    w = np.hanning(n)
    k = np.arange(n)
    power = np.zeros(n // 2 + 1)
    for sl in segments:
        seg = x[sl]
        seg = seg - np.polyval(np.polyfit(k, seg, 1), k)
        power += np.abs(np.fft.rfft(seg * w)) ** 2
    power /= len(segments)
    f = np.fft.rfftfreq(n, period_s)
    above = f >= min_hz
    if not above.any():
        return float("nan"), float("nan"), float("nan")
    i = np.flatnonzero(above)[np.argmax(power[above] * f[above] ** 2)]
    amplitude = 2.0 * np.sqrt(power[i]) / w.sum()
    # Parseval with the Hann window's power: mean(x²) = Σ|X|²·(2 for one-sided) / (n·Σw²)
    one_sided = power[above] * np.where(f[above] < f[-1], 2.0, 1.0)
    rms = np.sqrt(one_sided.sum() / (n * np.dot(w, w)))
    return float(f[i]), float(amplitude), float(rms)
