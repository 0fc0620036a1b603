"""Steady-state error band: statistics of e = x_m − x_ref (m) over the steady window."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ._signals import require_finite, unpack
from .errors import EmptyWindowError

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
    for name in ("x_m", "x_ref"):
        require_finite(name, t, v[name], lo, hi)
    e = v["x_m"][lo:hi] - v["x_ref"][lo:hi]
    p1, p99 = np.percentile(e, [1.0, 99.0])
    e_min, e_max = float(e.min()), float(e.max())
    return ErrorBand(band=(e_min, e_max), rms=float(np.sqrt(np.dot(e, e) / e.size)),
                     mean=float(e.mean()), p1=float(p1), p99=float(p99),
                     max_abs=max(-e_min, e_max), n_samples=int(e.size),
                     window=(float(t[lo]), float(t[hi - 1])))
