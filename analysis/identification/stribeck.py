"""Least-squares fit of the Stribeck curve per direction (paper Table 1, eq. 12 at steady state).

F_ss(v) = F_c + (F_s − F_c)·exp(−(v/v_s)²) + σ2·v on magnitudes (|v|, |F|) of one direction;
confidence intervals (95 %) from the fit's covariance with Student's t on n − 4 degrees of
freedom (``scipy.optimize.least_squares``).

Dithered speeds are left out first. The slope of that curve, σ2 − 2·(F_s − F_c)·(v/v_s²)·
exp(−(v/v_s)²), never exceeds σ2 when F_s >= F_c, so between two speeds v1 < v2 the steady
friction rises by at most σ2·(v2 − v1) (+ F_c − F_s if F_s < F_c). A speed whose friction is
lower than at a faster one by more than that, and by more than :data:`DITHER_Z` standard errors,
is not steady LuGre sliding: at the slowest speeds the loop's command noise makes the spool
velocity reverse (docs/identification.md), which lowers the mean friction.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np
from scipy import optimize, stats

from .errors import IdentificationError
from .segments import Sliding

PARAMS = ("F_s", "F_c", "v_s", "sigma2")
MIN_SPEEDS = 5  # distinct speeds per direction: 4 parameters and at least one to spare
SPREAD = 2.0  # the speeds must reach below v_s / SPREAD and above SPREAD·v_s
# largest 95 % half-width (fraction of the value) of a determined parameter: the accuracy the
# controller's feed-forward is specified with (issue #5: F_s, F_c 2 %, v_s, sigma2 10 %)
MAX_REL_CI = {"F_s": 0.02, "F_c": 0.02, "v_s": 0.10, "sigma2": 0.10}
DITHER_Z = 4.0  # standard errors of a friction drop towards lower speed (as segments' jitter_z)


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
    left_out_speeds: tuple[float, ...] = ()  # |v_ref| of the dithered speeds left out (m/s)
    left_out: tuple[str, ...] = ()  # and why


def speed_of(point: Sliding) -> float:
    """The reference speed |v_ref| (m/s) that groups a point's repeats."""
    return round(abs(point.v_ref), 9)


def stribeck(v: np.ndarray, F_s: float, F_c: float, v_s: float, sigma2: float) -> np.ndarray:
    """Steady friction magnitude F_ss(|v|) (N)."""
    return F_c + (F_s - F_c) * np.exp(-((v / v_s) ** 2)) + sigma2 * v


def fit_direction(points: Sequence[Sliding], direction: str) -> StribeckFit:
    """Fit the segments of one direction (``positive``: v > 0) after leaving out dithered speeds
    (module docstring); IdentificationError when the speeds cannot determine the four
    parameters to :data:`MAX_REL_CI`."""
    points, dropped, why = _without_dithered(list(points), direction)
    note = (f" (left out as dithered: {', '.join(f'{s * 1e3:.3g}' for s in dropped)} mm/s)"
            if dropped else "")
    speeds = sorted({speed_of(p) for p in points})
    if len(speeds) < MIN_SPEEDS:
        raise IdentificationError(
            f"{direction} direction: steady segments at {len(speeds)} speed(s) "
            f"({', '.join(f'{s * 1e3:.3g}' for s in speeds) or 'none'} mm/s){note}; the fit of "
            f"F_s, F_c, v_s, sigma2 needs at least {MIN_SPEEDS}")
    fit = _fit(points, dropped, why)
    if not (min(fit.v) * SPREAD <= fit.v_s <= max(fit.v) / SPREAD):
        raise IdentificationError(
            f"{direction} direction: the fitted v_s = {fit.v_s * 1e3:.3g} mm/s is not inside the "
            f"steady speeds ({', '.join(f'{s * 1e3:.3g}' for s in speeds)} mm/s){note} with a "
            f"factor {SPREAD:g} to spare: steady segments are needed well below and well above "
            "v_s")
    _check_determined(fit, speeds, direction, note)
    return fit


def provisional_fit(points: Sequence[Sliding], direction: str) -> StribeckFit:
    """The least-squares fit of :func:`fit_direction` (dithered speeds left out first) WITHOUT
    its checks: PROVISIONAL, possibly undetermined or biased. The two-pass sweep's first pass
    uses it as a preliminary friction model (docs/identification.md), never as a result.
    IdentificationError only when there are fewer points than parameters."""
    points, dropped, why = _without_dithered(list(points), direction)
    if len(points) < len(PARAMS):
        raise IdentificationError(
            f"{direction} direction: {len(points)} steady segment(s); even a provisional "
            f"least-squares fit of {', '.join(PARAMS)} needs {len(PARAMS)}")
    return _fit(points, dropped, why)


def _fit(points: list[Sliding], dropped: list[float], why: list[str]) -> StribeckFit:
    """Least squares on the points with 95 % half-widths (Student's t on n − 4), no checks."""
    v = np.abs([p.v for p in points])
    f = np.abs([p.F for p in points])
    res = _least_squares(v, f)
    F_s, F_c, v_s, s2 = (float(x) for x in res.x)
    dof = len(v) - len(PARAMS)
    s2_res = float(res.fun @ res.fun) / max(dof, 1)
    cov = np.linalg.pinv(res.jac.T @ res.jac) * s2_res
    half = stats.t.ppf(0.975, max(dof, 1)) * np.sqrt(np.clip(np.diag(cov), 0, None))
    return StribeckFit(F_s, F_c, v_s, s2, dict(zip(PARAMS, (float(h) for h in half))),
                       v.tolist(), f.tolist(), float(np.sqrt(s2_res)), tuple(dropped), tuple(why))


def _without_dithered(points: list[Sliding], direction: str
                      ) -> tuple[list[Sliding], list[float], list[str]]:
    """The points without the dithered speeds (module docstring), those speeds (m/s) and why,
    refitting σ2 after each round."""
    dropped, why = [], []
    while len({speed_of(p) for p in points}) >= MIN_SPEEDS:
        v, f = np.abs([p.v for p in points]), np.abs([p.F for p in points])
        F_s, F_c, _, sigma2 = _least_squares(v, f).x
        groups = _speed_means(points)
        low = {}
        for j, (s_j, v_j, f_j, e_j) in enumerate(groups):
            for s_k, v_k, f_k, e_k in groups[j + 1:]:
                excess = f_k - f_j - sigma2 * (v_k - v_j) - max(F_c - F_s, 0.0)
                if excess > DITHER_Z * math.hypot(e_j, e_k):
                    low[s_j] = (f"{direction} direction: the {s_j * 1e3:.3g} mm/s segments are "
                                f"left out as dithered: their friction {f_j:.5g} N is "
                                f"{f_k - f_j:.2g} N below that at {s_k * 1e3:.3g} mm/s, where "
                                f"LuGre's steady curve rises by at most {f_k - f_j - excess:.2g} N "
                                f"(sigma2 = {sigma2:.4g} N*s/m)")
                    break
        if not low:
            break
        dropped += sorted(low)
        why += [low[s] for s in sorted(low)]
        points = [p for p in points if speed_of(p) not in low]
    return points, dropped, why


def _speed_means(points: Sequence[Sliding]) -> list[tuple[float, float, float, float]]:
    """Per reference speed, in increasing order: (|v_ref|, mean |v| (m/s), mean |F| (N), its
    standard error from the segments' (N))."""
    by_speed: dict[float, list[Sliding]] = {}
    for p in points:
        by_speed.setdefault(speed_of(p), []).append(p)
    return [(s, float(np.mean(np.abs([p.v for p in ps]))),
             float(np.mean(np.abs([p.F for p in ps]))),
             math.sqrt(sum(p.F_sem ** 2 for p in ps)) / len(ps))
            for s, ps in sorted(by_speed.items())]


def _check_determined(fit: StribeckFit, speeds: list[float], direction: str,
                      note: str = "") -> None:
    """IdentificationError if a parameter's 95 % half-width exceeds :data:`MAX_REL_CI`."""
    loose = [k for k in PARAMS if not fit.ci[k] <= MAX_REL_CI[k] * max(getattr(fit, k), 1e-12)]
    if not loose:
        return
    logs = np.diff(np.log(speeds))
    i = int(np.argmax(logs))
    raise IdentificationError(
        f"{direction} direction: {', '.join(loose)} not determined by the steady segments ("
        + ", ".join(f"{k} = {getattr(fit, k):.4g} ± {fit.ci[k]:.2g}, "
                    f"{fit.ci[k] / max(getattr(fit, k), 1e-12):.1%} where at most "
                    f"{MAX_REL_CI[k]:.0%} is needed" for k in loose)
        + f"); the widest gap between steady speeds is {speeds[i] * 1e3:.3g}.."
        f"{speeds[i + 1] * 1e3:.3g} mm/s{note}: add speeds there, or make them steady")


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
