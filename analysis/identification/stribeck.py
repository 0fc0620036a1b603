"""Least-squares fit of the Stribeck curve per direction (paper Table 1, eq. 12 at steady state).

F_ss(v) = F_c + (F_s − F_c)·exp(−(v/v_s)²) + σ2·v on magnitudes (|v|, |F|) of one direction;
confidence intervals (95 %) from the fit's covariance with Student's t on n − 4 degrees of
freedom (``scipy.optimize.least_squares``).
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np
from scipy import optimize, stats

from .errors import IdentificationError
from .segments import Sliding

PARAMS = ("F_s", "F_c", "v_s", "sigma2")
MIN_SPEEDS = 5  # distinct speeds per direction: 4 parameters and at least one to spare
SPREAD = 2.0  # the speeds must reach below v_s / SPREAD and above SPREAD·v_s
MAX_REL_CI = {"F_s": 0.05, "F_c": 0.05, "v_s": 0.25, "sigma2": 0.25}  # else: not determined


class StribeckFit(NamedTuple):
    """One direction's fit (magnitudes, SI) with 95 % confidence half-widths."""

    F_s: float  # N
    F_c: float  # N
    v_s: float  # m/s
    sigma2: float  # N·s/m
    ci: dict[str, float]  # half-widths, same keys and units
    v: list[float]  # |v| of the points used (m/s)
    F: list[float]  # |F| of the points (N)
    rms_residual_n: float


def stribeck(v: np.ndarray, F_s: float, F_c: float, v_s: float, sigma2: float) -> np.ndarray:
    """Steady friction magnitude F_ss(|v|) (N)."""
    return F_c + (F_s - F_c) * np.exp(-((v / v_s) ** 2)) + sigma2 * v


def fit_direction(points: Sequence[Sliding], direction: str) -> StribeckFit:
    """Fit the segments of one direction (``positive``: v > 0); IdentificationError when the
    speeds cannot determine the four parameters."""
    v = np.abs([p.v for p in points])
    f = np.abs([p.F for p in points])
    speeds = sorted({round(abs(p.v_ref), 9) for p in points})
    if len(speeds) < MIN_SPEEDS:
        raise IdentificationError(
            f"{direction} direction: steady segments at {len(speeds)} speed(s) "
            f"({', '.join(f'{s * 1e3:.3g}' for s in speeds) or 'none'} mm/s); the fit of "
            f"F_s, F_c, v_s, sigma2 needs at least {MIN_SPEEDS}")
    res = _least_squares(v, f)
    F_s, F_c, v_s, s2 = (float(x) for x in res.x)
    if not (v.min() * SPREAD <= v_s <= v.max() / SPREAD):
        raise IdentificationError(
            f"{direction} direction: the fitted v_s = {v_s * 1e3:.3g} mm/s is not inside the "
            f"steady speeds ({', '.join(f'{s * 1e3:.3g}' for s in speeds)} mm/s) with a factor "
            f"{SPREAD:g} to spare: steady segments are needed well below and well above v_s")
    dof = len(v) - len(PARAMS)
    s2_res = float(res.fun @ res.fun) / max(dof, 1)
    cov = np.linalg.pinv(res.jac.T @ res.jac) * s2_res
    half = stats.t.ppf(0.975, max(dof, 1)) * np.sqrt(np.clip(np.diag(cov), 0, None))
    fit = StribeckFit(F_s, F_c, v_s, s2, dict(zip(PARAMS, (float(h) for h in half))),
                      v.tolist(), f.tolist(), float(np.sqrt(s2_res)))
    _check_determined(fit, speeds, direction)
    return fit


def _check_determined(fit: StribeckFit, speeds: list[float], direction: str) -> None:
    """IdentificationError if a parameter's 95 % half-width exceeds :data:`MAX_REL_CI`."""
    loose = [k for k in PARAMS if not fit.ci[k] <= MAX_REL_CI[k] * max(getattr(fit, k), 1e-12)]
    if not loose:
        return
    logs = np.diff(np.log(speeds))
    i = int(np.argmax(logs))
    raise IdentificationError(
        f"{direction} direction: {', '.join(loose)} not determined by the steady segments ("
        + ", ".join(f"{k} = {getattr(fit, k):.4g} ± {fit.ci[k]:.2g}" for k in loose)
        + f"); the widest gap between steady speeds is {speeds[i] * 1e3:.3g}.."
        f"{speeds[i + 1] * 1e3:.3g} mm/s: add speeds there, or make them steady")


def _least_squares(v: np.ndarray, f: np.ndarray) -> optimize.OptimizeResult:
    """The best of fits started from v_s guesses spread over the measured speeds (the cost
    has local minima where v_s runs off to a bound)."""
    lo = np.array([0.0, 0.0, 0.05 * v.min(), 0.0])
    hi = np.array([np.inf, np.inf, 20 * v.max(), np.inf])
    best = None
    for v_s0 in np.geomspace(v.min(), v.max(), 9):
        x0 = np.array([f[np.argmin(v)], max(f.min() - 1e-9, 0.0), v_s0, 0.0])
        res = optimize.least_squares(lambda p: stribeck(v, *p) - f, np.clip(x0, lo, hi),
                                     bounds=(lo, hi), x_scale=np.array([100.0, 100.0, 0.01, 500.0]))
        if best is None or res.cost < best.cost:
            best = res
    return best


def fit_both(points: Sequence[Sliding]) -> dict[str, StribeckFit]:
    """``{"positive": …, "negative": …}`` from all steady segments."""
    return {"positive": fit_direction([p for p in points if p.v > 0], "positive"),
            "negative": fit_direction([p for p in points if p.v < 0], "negative")}
