"""Dynamic parameters from small position steps at rest (paper eqs. 32 and 36, Table 2).

At rest the bristle carries the whole friction force, F_f = σ0·z (ż = v = 0). During a slow,
monotone presliding step of sign s the LuGre state follows dz/dx = 1 − s·z/g(0) with
σ0·g(0) = F_s of that direction, so between two rests (x1, F1) → (x2, F2)

    σ0·(x2 − x1) = s·F_s·ln((1 − s·F1/F_s) / (1 − s·F2/F_s)),

exact for the LuGre model and reducing to σ0 = ΔF/Δx for small |F|/F_s. The paper's steady
presliding displacement is reported as x_s = F_c/σ0 (eq. 32). σ1 follows from eq. (36),
σ1 + σ2 = 2ξ·√(m_m·(k_mk + σ0)), ξ = 0.7.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np
from scipy import stats

from .errors import IdentificationError
from .segments import Hold, SegmentOptions
from .stribeck import StribeckFit
from .valve import Valve

XI = 0.7  # damping ratio of eq. (36), the paper's choice
MIN_STEPS = 2


class Step(NamedTuple):
    run: str
    t: float  # run time of the hold after the step (s)
    dx: float  # measured displacement (m)
    F1: float  # friction at rest before and after (N)
    F2: float
    sigma0: float  # N/m


class Presliding(NamedTuple):
    sigma0: float  # N/m
    sigma0_ci: float  # 95 % half-width (N/m)
    steps: list[Step]


def step_sigma0(dx: float, F1: float, F2: float, F_s: float) -> float:
    """σ0 (N/m) from one presliding step; NaN when a rest force is beyond ±F_s."""
    s = math.copysign(1.0, dx)
    a, b = 1.0 - s * F1 / F_s, 1.0 - s * F2 / F_s
    if a <= 0.0 or b <= 0.0 or dx == 0.0:
        return math.nan
    return s * F_s * math.log(a / b) / dx


def fit_sigma0(holds: Sequence[Hold], fits: dict[str, StribeckFit],
               opts: SegmentOptions = SegmentOptions()) -> Presliding:
    """σ0 from every pair of consecutive holds of a run that are one small step apart."""
    steps = []
    for h1, h2 in zip(holds, holds[1:]):
        dx = h2.x - h1.x
        if (h1.run != h2.run or not 0.0 < abs(h2.x_ref - h1.x_ref) <= opts.max_step_m
                or abs(dx) > opts.max_step_m):  # a step that slid is not presliding
            continue
        F_s = fits["positive" if dx > 0 else "negative"].F_s
        s0 = step_sigma0(dx, h1.F, h2.F, F_s)
        if math.isfinite(s0) and s0 > 0.0:
            steps.append(Step(h2.run, h2.t0, dx, h1.F, h2.F, s0))
    if len(steps) < MIN_STEPS:
        raise IdentificationError(
            f"presliding: {len(steps)} usable step(s) between holds (need {MIN_STEPS}): run "
            "small position steps (at most "
            f"{opts.max_step_m * 1e6:.0f} um, holding each) inside the static-friction region")
    vals = np.array([s.sigma0 for s in steps])
    half = float(stats.t.ppf(0.975, len(vals) - 1) * vals.std(ddof=1) / math.sqrt(len(vals)))
    return Presliding(float(np.median(vals)), half, steps)


def critical_damping(sigma0: float, valve: Valve) -> float:
    """2·√(m_m·(k_mk + σ0)) (N·s/m): σ1 + σ2 at ξ = 1 in eq. (36)."""
    return 2.0 * math.sqrt(valve.m_m * (valve.k_mk + sigma0))


def sigma1_eq36(sigma0: float, sigma2: float, valve: Valve, xi: float = XI) -> float:
    """σ1 = 2ξ·√(m_m·(k_mk + σ0)) − σ2 (N·s/m), eq. (36)."""
    return xi * critical_damping(sigma0, valve) - sigma2


def sigma1_ci(sigma0: float, sigma0_ci: float, sigma2_ci: float, valve: Valve,
              xi: float = XI) -> float:
    """95 % half-width of eq. (36)'s σ1 from those of σ0 and σ2 (first order, independent)."""
    d0 = xi * math.sqrt(valve.m_m / (valve.k_mk + sigma0)) * sigma0_ci
    return math.hypot(d0, sigma2_ci)
