"""Flat, JSON-friendly summaries of a run's metrics (SI: m, s; NaN becomes None)."""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any

import numpy as np
import pandas as pd

from .band import DEFAULT_SETTLE_S, ErrorBand, ErrorBandStream, error_band
from .dead_zone import DeadZoneLag, DeadZoneStream, dead_zone_lag
from .friction_estimate import (DEFAULT_ESTIMATE_SETTLE_S, FrictionEstimate, final_ratios,
                                friction_estimation)
from .health import SampleGaps, event_counts, sample_gaps
from .reversal import DEFAULT_MIN_SPACING_S, ReversalDwell, ReversalDwellStream, reversal_dwell
from .sliding import SlidingStream, sliding_quality
from .velocity import DEFAULT_SMOOTHING_S


def summarise(x_ref: pd.Series, x_m: pd.Series, *, dead_band_m: float,
              dwell_threshold_m_s: float, v_hat: pd.Series | None = None,
              v_ref: pd.Series | None = None, settle_s: float = DEFAULT_SETTLE_S,
              window_s: tuple[float, float] | None = None,
              min_spacing_s: float = DEFAULT_MIN_SPACING_S,
              smoothing_s: float = DEFAULT_SMOOTHING_S,
              current_a: pd.Series | None = None) -> dict[str, Any]:
    """Error band, dead-zone lag, reversal dwell and, given ``v_hat`` and ``v_ref``, the sliding
    quality (:func:`~.sliding.sliding_quality`; ``current_a`` adds the current ripple) of ``x_m``
    against ``x_ref`` as a flat dict.

    Arguments as for :func:`error_band`, :func:`dead_zone_lag` and :func:`reversal_dwell`.
    ``dead_zone_lag_s`` and ``reversal_dwell_s`` list the completed passages/reversals only
    (their times in ``*_t_s``); incomplete ones are counted and their times listed.
    """
    band = error_band(x_m, x_ref, settle_s=settle_s, window_s=window_s)
    dz = dead_zone_lag(x_ref, x_m, dead_band_m=dead_band_m)
    rd = reversal_dwell(x_ref, threshold_m_s=dwell_threshold_m_s, v_hat=v_hat, x_m=x_m,
                        v_ref=v_ref, min_spacing_s=min_spacing_s, smoothing_s=smoothing_s)
    out = _events(band, dz, rd, dead_band_m, dwell_threshold_m_s)
    if v_hat is not None and v_ref is not None and window_s is None:
        out.update(_sliding(x_ref, v_ref, x_m, v_hat, current_a, dead_band_m, settle_s))
    return out


class SummaryStream:
    """:func:`summarise` of a run (v̂ and v_ref given, no ``window_s``) given a window of
    samples at a time, with the bounded state of each metric's stream; ``n_max`` bounds the
    run's samples (for the error band's percentiles, :class:`~.band.ErrorBandStream`)."""

    def __init__(self, *, dead_band_m: float, dwell_threshold_m_s: float,
                 settle_s: float = DEFAULT_SETTLE_S, n_max: int | None = None,
                 min_spacing_s: float = DEFAULT_MIN_SPACING_S, with_current: bool = False):
        self.dead_band_m, self.threshold = dead_band_m, dwell_threshold_m_s
        self.band = ErrorBandStream(settle_s=settle_s, n_max=n_max)
        self.dead_zone = DeadZoneStream(dead_band_m=dead_band_m)
        self.reversal = ReversalDwellStream(threshold_m_s=dwell_threshold_m_s,
                                            min_spacing_s=min_spacing_s)
        self.sliding = SlidingStream(centre_band_m=dead_band_m, settle_s=settle_s,
                                     with_current=with_current)

    def add(self, t: np.ndarray, x_ref: np.ndarray, x_m: np.ndarray, v_hat: np.ndarray,
            v_ref: np.ndarray, current_a: np.ndarray | None = None) -> None:
        """One window: times (s), reference and position (m), spool and reference velocity
        (m/s), pilot current (A)."""
        self.band.add(t, x_m, x_ref)
        self.dead_zone.add(t, x_ref, x_m)
        self.reversal.add(t, v_ref, v_hat)
        self.sliding.add(t, x_ref, v_ref, x_m, v_hat, current_a)

    def result(self) -> dict[str, Any]:
        """The flat summary of every window so far (as :func:`summarise`)."""
        out = _events(self.band.result(), self.dead_zone.result(), self.reversal.result(),
                      self.dead_band_m, self.threshold)
        return {**out, **_flat(self.sliding.result(), SLIDING_FIELDS)}


def _events(band: ErrorBand, dz: DeadZoneLag, rd: ReversalDwell, dead_band_m: float,
            dwell_threshold_m_s: float) -> dict[str, Any]:
    return {
        "error_band_m": list(band.band), "error_rms_m": band.rms, "error_mean_m": band.mean,
        "error_max_abs_m": band.max_abs, "error_p1_m": band.p1, "error_p99_m": band.p99,
        "error_n_samples": band.n_samples, "error_window_s": list(band.window),
        "dead_zone_band_m": dead_band_m,
        "dead_zone_lag_s": [p.lag_s for p in dz.passages if p.completed],
        "dead_zone_t_s": [p.t_ref_exit_s for p in dz.passages if p.completed],
        "dead_zone_lag_max_s": _json(dz.max_lag_s), "dead_zone_passages": len(dz.passages),
        "dead_zone_incomplete": dz.n_incomplete,
        "dead_zone_incomplete_t_s": [p.t_ref_exit_s for p in dz.passages if not p.completed],
        "reversal_threshold_m_s": dwell_threshold_m_s,
        "reversal_dwell_s": [r.dwell_s for r in rd.reversals if r.completed],
        "reversal_t_s": [r.t_reversal_s for r in rd.reversals if r.completed],
        "reversal_dwell_max_s": _json(rd.max_dwell_s), "reversals": len(rd.reversals),
        "reversal_incomplete": rd.n_incomplete,
        "reversal_incomplete_t_s": [r.t_reversal_s for r in rd.reversals if not r.completed],
    }


#: summary key → attribute of :class:`~.sliding.Sliding` / of the friction estimation's result
SLIDING_FIELDS = {"sliding_n_samples": "n_samples",
                  "sliding_velocity_error_rms_m_s": "velocity_error_rms_m_s",
                  "reverse_motion_share": "reverse_motion_share",
                  "chatter_freq_hz": "chatter_freq_hz", "chatter_amplitude_m": "chatter_amplitude_m",
                  "chatter_rms_m": "chatter_rms_m", "current_ripple_a": "current_ripple_a"}
ESTIMATE_FIELDS = {"friction_estimate_n_samples": "n_samples",
                   "friction_estimate_error_rms_n": "error_rms_n",
                   "friction_estimate_error_mean_n": "error_mean_n",
                   "sigma0_hat_ratio": "sigma0_ratio", "sigma1_hat_ratio": "sigma1_ratio",
                   "sigma_hat_ratio": "sigma_ratio"}


def _flat(result: Any, fields: dict[str, str]) -> dict[str, Any]:
    """``fields``' keys with the JSON-safe values of the attributes they name."""
    return {key: _json(getattr(result, attr)) for key, attr in fields.items()}


def _sliding(x_ref: pd.Series, v_ref: pd.Series, x_m: pd.Series, v_m: pd.Series,
             current_a: pd.Series | None, dead_band_m: float, settle_s: float) -> dict[str, Any]:
    sq = sliding_quality(x_ref, v_ref, x_m, v_m, current_a=current_a,
                         centre_band_m=dead_band_m, settle_s=settle_s)
    return _flat(sq, SLIDING_FIELDS)


def summarise_friction_estimate(x_ref: pd.Series, v_ref: pd.Series, f_hat: pd.Series,
                                f_true: pd.Series | None = None, *, dead_band_m: float,
                                estimates: tuple[float, float, float] = (math.nan,) * 3,
                                truth: tuple[float, float, float] = (math.nan,) * 3,
                                settle_s: float = DEFAULT_ESTIMATE_SETTLE_S) -> dict[str, Any]:
    """The friction estimation (:func:`~.friction_estimate.friction_estimation`: F̂_f against
    the true friction over the sliding samples after ``settle_s``, final σ̂ over the truth) as a
    flat dict; the centre band is the dead band ``dead_band_m``."""
    fe = friction_estimation(x_ref, v_ref, f_hat, f_true, estimates=estimates, truth=truth,
                             centre_band_m=dead_band_m, settle_s=settle_s)
    return _flat(fe, ESTIMATE_FIELDS)


def summarise_friction_stream(error: tuple[int, float, float],
                              estimates: tuple[float, float, float],
                              truth: tuple[float, float, float]) -> dict[str, Any]:
    """:func:`summarise_friction_estimate` from a :class:`~.friction_estimate.
    FrictionEstimateStream`'s ``error`` (samples, RMS, mean; N) and the final σ̂ and σ."""
    return _flat(FrictionEstimate(*error, *final_ratios(*estimates, *truth)), ESTIMATE_FIELDS)


def summarise_health(samples: pd.DataFrame | None = None, events: pd.DataFrame | None = None,
                     *, period_s: float | None = None) -> dict[str, Any]:
    """Sample gaps and event counts as a flat dict (``events_<kind>`` per kind, lower case)."""
    gaps = None if samples is None else sample_gaps(samples, period_s=period_s)
    return health_summary(gaps, events)


def health_summary(gaps: SampleGaps | None, events: pd.DataFrame | None) -> dict[str, Any]:
    """:func:`summarise_health` of sample gaps found already (:class:`~.health.
    SampleGapsStream`) and the events."""
    out: dict[str, Any] = {}
    if gaps is not None:
        out.update({f"samples_{k}" if k == "n_samples" else k: _json(v)
                    for k, v in asdict(gaps).items()})
    if events is not None:
        counts = event_counts(events)
        out["deadline_misses"] = counts.occurrences["DEADLINE_MISS"]
        out["watchdog_trips"] = counts.occurrences["WATCHDOG_TRIP"]
        out["sample_gap_events"] = counts.occurrences["SAMPLE_GAP"]
        out.update({f"events_{k.lower()}": v for k, v in counts.occurrences.items()})
    return out


def _json(value: float | int) -> float | int | None:
    return None if isinstance(value, float) and not math.isfinite(value) else value
