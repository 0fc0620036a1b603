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

:class:`SlidingStream` computes the same a window at a time with bounded state (sums, the Welch
power sum and fewer than one segment of samples per line), for runs too long to hold in memory;
:func:`sliding_quality` is one stream fed one window.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.lib.stride_tricks import sliding_window_view

from ._signals import FiniteTally, unpack
from .band import window_slice
from .errors import EmptyWindowError, MetricsError, MisalignedInputError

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
    stream = SlidingStream(centre_band_m=centre_band_m, settle_s=settle_s, v_min_m_s=v_min_m_s,
                           chatter_min_hz=chatter_min_hz, with_current="current_a" in s)
    stream.add(t, s["x_ref"], s["v_ref"], s["x_m"], s["v_m"], s.get("current_a"))
    return stream.result()


class SlidingSamples:
    """The sliding samples (:func:`sliding_mask`) of a run seen a window at a time, and the
    non-finite tallies of the named signals there. The settling window starts at the first
    sample's time + ``settle_s`` (s)."""

    def __init__(self, names: tuple[str, ...], *, settle_s: float, v_min_m_s: float,
                 centre_band_m: float):
        self.settle_s, self.v_min_m_s, self.centre_band_m = settle_s, v_min_m_s, centre_band_m
        self.tallies = {name: FiniteTally(name) for name in names}
        self.span: tuple[float, float] | None = None  # first and last sample time (s)
        self.n_seen = self.n_settled = self.n_sliding = 0  # samples: all, after settle_s, sliding

    def select(self, t: np.ndarray, x_ref: np.ndarray, v_ref: np.ndarray,
               signals: dict[str, np.ndarray]) -> np.ndarray:
        """The sliding mask of one window (times ``t``, s; ``x_ref`` m, ``v_ref`` m/s); tallies
        the non-finite ``signals`` there (sample index: among the run's sliding samples)."""
        _check_window(t, self.span, x_ref, v_ref, *signals.values())
        if t.size == 0:
            return np.zeros(0, dtype=bool)
        first = t[0] if self.span is None else self.span[0]
        self.span = (float(first), float(t[-1]))
        settled = t >= first + self.settle_s
        mask = settled & (np.abs(v_ref) > self.v_min_m_s) & (np.abs(x_ref) > self.centre_band_m)
        for name, tally in self.tallies.items():
            tally.add(t[mask], signals[name][mask], self.n_sliding)
        self.n_seen += t.size
        self.n_settled += int(np.count_nonzero(settled))
        self.n_sliding += int(np.count_nonzero(mask))
        return mask

    @property
    def finite(self) -> bool:
        """No non-finite value among the sliding samples so far."""
        return not any(tally.count for tally in self.tallies.values())

    def require_window(self) -> None:
        """Raise :class:`EmptyWindowError` as :func:`~.band.window_slice` would over the run."""
        if self.span is None:
            raise EmptyWindowError("no samples at all")
        if self.n_settled == 0:
            first, last = self.span
            raise EmptyWindowError(f"no samples in the window [{first + self.settle_s:.6g}, "
                                   f"{np.inf:.6g}] s (data span [{first:.6g}, {last:.6g}] s)")

    def require_finite(self) -> None:
        """Raise :class:`~.errors.NonFiniteInputError` for the first signal with a non-finite
        sliding sample."""
        for tally in self.tallies.values():
            tally.check()


def _check_window(t: np.ndarray, span: tuple[float, float] | None, *signals: np.ndarray) -> None:
    """Raise :class:`MisalignedInputError` unless the window's times (s) are strictly increasing,
    continue ``span`` and every signal has one value per time."""
    if any(np.shape(x) != t.shape for x in signals) or t.ndim != 1:
        raise MisalignedInputError(f"window signals must be 1-D with {t.size} samples like t")
    if t.size and not (np.all(np.diff(t) > 0) and (span is None or t[0] > span[1])):
        raise MisalignedInputError("window times (s) must be strictly increasing and continue "
                                   "the previous window")


class SlidingStream:
    """:func:`sliding_quality` fed a window at a time (numpy float64 arrays, t in s), with
    bounded state: the sums of the sliding samples, the Welch power sums and, per line (position
    error, current), the < n samples of a Welch segment straddling the window edge.

    The sample period (s), which sets the segment length n and the frequency axis, is the
    median spacing of the first window with ≥ 2 samples (a single leading sample counts with
    the next window); for a run fed as one window it is the whole-run median used before.
    """

    def __init__(self, *, centre_band_m: float, settle_s: float,
                 v_min_m_s: float = DEFAULT_V_MIN_M_S,
                 chatter_min_hz: float = DEFAULT_CHATTER_MIN_HZ, with_current: bool = False):
        names = ("x_ref", "v_ref", "x_m", "v_m") + (("current_a",) if with_current else ())
        self._samples = SlidingSamples(names, settle_s=settle_s, v_min_m_s=v_min_m_s,
                                       centre_band_m=centre_band_m)
        self._chatter_min_hz, self._with_current = chatter_min_hz, with_current
        self._welch = _Welch(lines=2 if with_current else 1)
        self.period_s: float | None = None  # None until two samples are seen
        self._dv2 = 0.0  # Σ (v − v_ref)² (m²/s²)
        self._reverse = 0  # sliding samples moving against the reference

    def add(self, t: np.ndarray, x_ref: np.ndarray, v_ref: np.ndarray, x_m: np.ndarray,
            v_m: np.ndarray, current_a: np.ndarray | None = None) -> None:
        """One window: numpy float64 arrays, t in s since the run's first sample, strictly
        increasing and continuing the previous window; positions m, velocities m/s, current A."""
        if (current_a is not None) != self._with_current:
            raise MetricsError("current_a must be given exactly when with_current is set")
        signals = {"x_ref": x_ref, "v_ref": v_ref, "x_m": x_m, "v_m": v_m}
        signals.update({"current_a": current_a} if current_a is not None else {})
        previous = self._samples.span
        mask = self._samples.select(t, x_ref, v_ref, signals)
        self._set_period(t, previous)
        if not self._samples.finite:  # result() raises: nothing more to sum
            return
        dv = v_m[mask] - v_ref[mask]
        self._dv2 += float(np.sum(dv * dv))
        self._reverse += int(np.count_nonzero(np.sign(v_m[mask]) == -np.sign(v_ref[mask])))
        self._welch.add(mask, [x_m - x_ref] + ([current_a] if current_a is not None else []))

    def _set_period(self, t: np.ndarray, previous: tuple[float, float] | None) -> None:
        if self.period_s is None:
            spaced = t if previous is None else np.concatenate(([previous[1]], t))
            if spaced.size >= 2:
                self.period_s = float(np.median(np.diff(spaced)))
                self._welch.start(max(round(SEGMENT_S / self.period_s), 8))

    @property
    def held_samples(self) -> int:
        """The most samples of one line kept between windows (< the segment length)."""
        return self._welch.held_samples

    def result(self) -> Sliding:
        """The sliding quality of the windows so far; raises as :func:`sliding_quality` would
        (:class:`EmptyWindowError` before :class:`~.errors.NonFiniteInputError`)."""
        self._samples.require_window()
        self._samples.require_finite()
        n, nan = self._samples.n_sliding, float("nan")
        if n == 0:
            return Sliding(0, nan, nan, nan, nan, nan, nan)
        period = self.period_s or 1.0  # a single sample: no segment anyway
        freq, amp, rms = self._welch.line(0, period, self._chatter_min_hz)
        ripple = self._welch.line(1, period, self._chatter_min_hz)[2] if self._with_current else nan
        return Sliding(n, float(np.sqrt(self._dv2 / n)), self._reverse / n, freq, amp, rms, ripple)


class _Welch:
    """Welch power sums (Hann window, each segment's linear trend removed) of ``lines`` signals
    over the non-overlapping n-sample segments of the contiguous sliding stretches, each
    stretch's first segment at its start; a window at a time, carrying < n samples per line."""

    def __init__(self, lines: int):
        self.n = 0  # segment length (samples); 0 until the sample period is known
        self.carry = [np.zeros(0)] * lines  # the open stretch's samples after its last segment
        self.power = [np.zeros(0)] * lines  # Σ |rfft(detrended segment · Hann)|²
        self.count = 0  # segments summed
        # the Hann window and the sample index minus its mean, once n is known
        self.window: np.ndarray = np.zeros(0)
        self.k: np.ndarray = np.zeros(0)

    def start(self, n: int) -> None:
        """Fix the segment length ``n`` (samples)."""
        self.n, self.power = n, [np.zeros(n // 2 + 1) for _ in self.power]
        self.window, self.k = np.hanning(n), np.arange(n) - (n - 1) / 2.0

    def add(self, mask: np.ndarray, lines: list[np.ndarray]) -> None:
        """One window's samples of each line (``mask``: the sliding ones)."""
        held = self.carry[0].size
        whole = np.concatenate((np.ones(held, dtype=bool), mask))
        starts, tail = _segment_starts(whole, self.n or whole.size + 1)
        for j, x in enumerate(lines):
            x = np.concatenate((self.carry[j], x))
            if starts.size:
                self.power[j] += _power(sliding_window_view(x, self.n)[starts], self.window,
                                        self.k)
            self.carry[j] = x[tail:].copy()  # a copy: the window itself is not kept
        self.count += starts.size

    @property
    def held_samples(self) -> int:
        """The most samples of one line kept (counting the base array of a view)."""
        return max((c if c.base is None else c.base).size for c in self.carry)

    def line(self, j: int, period_s: float, min_hz: float) -> tuple[float, float, float]:
        """(frequency (Hz) of line j's largest f²-weighted line, its sinusoidal amplitude
        there, its RMS above ``min_hz`` (Hz)); NaN without a segment or a bin above min_hz."""
        nan = float("nan")
        if self.count == 0:
            return nan, nan, nan
        power, w, n = self.power[j] / self.count, self.window, self.n
        f = np.fft.rfftfreq(n, period_s)
        above = f >= min_hz * (1 - 1e-9)  # a bin on min_hz counts, whatever its last bits
        if not above.any():
            return nan, nan, nan
        i = np.flatnonzero(above)[np.argmax(power[above] * f[above] ** 2)]
        amplitude = 2.0 * np.sqrt(power[i]) / w.sum()
        # Parseval with the Hann window's power: mean(x²) = Σ|X|²·(2 for one-sided) / (n·Σw²)
        one_sided = power[above] * np.where(f[above] < f[-1], 2.0, 1.0)
        rms = np.sqrt(one_sided.sum() / (n * np.dot(w, w)))
        return float(f[i]), float(amplitude), float(rms)


def _segment_starts(mask: np.ndarray, n: int) -> tuple[np.ndarray, int]:
    """(starts of the non-overlapping n-sample segments inside the True runs of ``mask``, each
    run's first at its start; start of the samples after the last segment of a run reaching
    the end, else ``mask.size``)."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    begin, end = edges[::2], edges[1::2]
    counts = (end - begin) // n
    first = np.repeat(np.cumsum(counts) - counts, counts)
    starts = np.repeat(begin, counts) + n * (np.arange(first.size) - first)
    open_run = end.size > 0 and end[-1] == mask.size
    return starts, int(begin[-1] + n * counts[-1]) if open_run else mask.size


def _power(segments: np.ndarray, window: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Σ over the rows of |rfft((row − its least-squares line) · window)|²; ``k``: the sample
    index minus its mean (the closed-form linear fit: slope Σk·(y − ȳ)/Σk², through ȳ)."""
    r = segments - segments.mean(axis=1, keepdims=True)
    r -= np.outer(r @ k / np.dot(k, k), k)
    spectrum = np.fft.rfft(r * window, axis=1)
    return np.sum(spectrum.real ** 2 + spectrum.imag ** 2, axis=0)
