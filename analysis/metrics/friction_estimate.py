"""Friction estimation: the law's friction estimate F̂_f against the simulated bench's truth.

* ``friction_estimate_error_rms_n``: RMS of F̂_f − F_f over the sliding samples
  (:func:`~.sliding.sliding_mask`) after ``settle_s`` (the estimates' convergence, 10 s by
  default, not the position error's settling window);
* ``friction_estimate_error_mean_n``: the mean of (F̂_f − F_f)·sign(v_ref) there, the
  estimate's excess in the direction of motion (> 0: over-compensation); signed F̂_f − F_f
  would cancel between the two directions;
* ``sigma0_hat_ratio``, ``sigma1_hat_ratio``, ``sigma_hat_ratio``: the adaptive law's final
  estimates over the bench's true parameters, σ̂0/σ0, σ̂1/σ1 and σ̂/(σ1 + σ2) (σ̂ multiplies
  v_r in u, so it estimates the bristle damping and the viscous friction together; see
  controller/tuning.py, whose start value is σ1 + σ2).

F̂_f and F_f share one sign: the friction force opposing the motion, m·ẍ = F − … − F_f on the
bench, and the law adds +F̂_f to its force demand. NaN where there is no estimate (the PID; the
feed-forward law's σ are fixed, not estimated) or no truth (a real bench).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from analysis.spec import DEFAULT_ESTIMATE_SETTLE_S

from ._signals import require_finite, unpack
from .errors import EmptyWindowError
from .sliding import DEFAULT_V_MIN_M_S, sliding_mask


@dataclass(frozen=True, slots=True)
class FrictionEstimate:
    """Friction estimation of one run (N, ratios −); NaN where there is nothing to compare."""

    n_samples: int  # sliding samples after the convergence window
    error_rms_n: float
    error_mean_n: float
    sigma0_ratio: float  # σ̂0/σ0 at the end
    sigma1_ratio: float  # σ̂1/σ1 at the end
    sigma_ratio: float  # σ̂/(σ1 + σ2) at the end


def friction_estimation(x_ref: pd.Series, v_ref: pd.Series, f_hat: pd.Series,
                        f_true: pd.Series | None, *, estimates: tuple[float, float, float],
                        truth: tuple[float, float, float], centre_band_m: float,
                        settle_s: float = DEFAULT_ESTIMATE_SETTLE_S,
                        v_min_m_s: float = DEFAULT_V_MIN_M_S) -> FrictionEstimate:
    """The friction estimation of a run: F̂_f (N) against the true ``f_true`` (N; None: no
    truth) as :func:`friction_estimate_error`, the final (σ̂0, σ̂1, σ̂) ``estimates`` against
    the true (σ0, σ1, σ2) ``truth`` as :func:`final_ratios`."""
    nan = float("nan")
    n, rms, mean = (0, nan, nan) if f_true is None else friction_estimate_error(
        x_ref, v_ref, f_hat, f_true, centre_band_m=centre_band_m, settle_s=settle_s,
        v_min_m_s=v_min_m_s)
    return FrictionEstimate(n, rms, mean, *final_ratios(*estimates, *truth))


def friction_estimate_error(x_ref: pd.Series, v_ref: pd.Series, f_hat: pd.Series,
                            f_true: pd.Series, *, centre_band_m: float, settle_s: float,
                            v_min_m_s: float = DEFAULT_V_MIN_M_S) -> tuple[int, float, float]:
    """(sliding samples, RMS of ``f_hat`` − ``f_true`` (N), mean of (``f_hat`` − ``f_true``)·
    sign(``v_ref``) (N)) over the sliding samples after ``settle_s``; NaN figures if there are
    none or ``f_hat`` is NaN throughout (no friction model). All series share one time index
    (s)."""
    t, s = unpack(x_ref=x_ref, v_ref=v_ref, f_hat=f_hat, f_true=f_true)
    nan = float("nan")
    if np.isnan(s["f_hat"]).all():
        return 0, nan, nan
    try:
        mask = sliding_mask(t, s["x_ref"], s["v_ref"], settle_s=settle_s, v_min_m_s=v_min_m_s,
                            centre_band_m=centre_band_m)
    except EmptyWindowError:  # the run is shorter than the convergence window
        return 0, nan, nan
    for name in ("f_hat", "f_true"):
        require_finite(name, t[mask], s[name][mask])
    n = int(mask.sum())
    if n == 0:
        return 0, nan, nan
    d = s["f_hat"][mask] - s["f_true"][mask]
    return n, float(np.sqrt(np.mean(d * d))), float(np.mean(d * np.sign(s["v_ref"][mask])))


def final_ratios(s0_hat: float, s1_hat: float, s_hat: float, sigma0: float, sigma1: float,
                 sigma2: float) -> tuple[float, float, float]:
    """(σ̂0/σ0, σ̂1/σ1, σ̂/(σ1 + σ2)) of final estimates (N/m, N·s/m) and true parameters; NaN
    where either side is NaN or the truth is 0."""
    return _ratio(s0_hat, sigma0), _ratio(s1_hat, sigma1), _ratio(s_hat, sigma1 + sigma2)


def _ratio(a: float, b: float) -> float:
    return float(a) / float(b) if np.isfinite(a) and np.isfinite(b) and b != 0.0 else float("nan")
