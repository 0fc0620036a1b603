"""Adaptive LuGre friction compensation (docs/design.md section 3, the paper's law corrected).

e = x̂ − x_d, ε = ė + λ·e, v_r = desired velocity at t_k + lead, h = |v_r|/g(v_r):

- u = −k·ε + m_m·(ẍ_d − λ·ė) + k_mk·x̂ + F_mk0·sign(x_d) + w(t)·(σ̂0·ẑ0 − σ̂1·h·ẑ1 + σ̂·v_r)
- ẑ0' = v_r − h·ẑ0 − γ0·ε,  ẑ1' = v_r − h·ẑ1 + γ1·h·ε   (exact exponential update)
- σ̂0' = −r0·ε·ẑ0,  σ̂1' = r1·ε·h·ẑ1,  σ̂' = −r2·ε·v_r       (projected onto bounds)

Discrete-loop measures: small γ (γ = 1 diverges at 1 kHz), v_r instead of v̂ in the observers,
h and the σ̂ regressor, adaptation and observer injection frozen while |x_d| < freeze_band_m,
adaptation frozen while the spool does not follow the reference (``track_band_m_s``,
:func:`tracking`), F_mk0·sign flipped preload_delay_s after the reference's zero crossing,
the flip put through the inverse of the actuator lag (``preload_lag_s``, :func:`preload_lead`);
above ``inject_v_ref`` γ0 grows with |v_r| so that the injection's equivalent velocity gain F·γ0/|v_r| does not fall.

Two further measures (docs/controller-tuning.md section 9):
- ``pid`` set: the first three terms are replaced by the feed-forward baseline's
  PID(e) + m_m·ẍ_d + k_mk·x_d. At 1 kHz with ~2 ms of loop delay −k·ε is either soft (the
  spool's creep-speed slips run ~250 µm) or, made as stiff as the PID (λ = 500 /s), hands the
  adaptation a 17× larger ε and runs away; the PID makes the loop stiff while ε keeps λ.
- w(t) = min(1, t/``ramp_s``): the friction estimate fades in from the run's start, while the
  adaptation moves the estimates off their start values. Over-compensated friction (estimates
  43 % above a −30 % bench) puts a stiff loop into a ±2.5 A limit cycle before they get there.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from valvebench.controller.laws import crossing
from valvebench.controller.laws.common import (Meas, ModelParams, observer_step, preload_sign,
                                               smooth_abs)
from valvebench.controller.laws.feedforward import pid_with_model
from valvebench.controller.laws.friction import Friction, g
from valvebench.controller.laws.pid import PIDParams


class AdaptiveParams(NamedTuple):
    """Gains (SI). Bounds are absolute values of the estimates."""

    k: float  # ε gain (N·s/m)
    lam: float  # λ (1/s)
    gamma0: float  # observer injection of ẑ0 (-)
    gamma1: float  # observer injection of ẑ1 (-)
    r0: float  # adaptation gain of σ̂0 (N/m³)
    r1: float  # adaptation gain of σ̂1 (N·s/m³)
    r2: float  # adaptation gain of σ̂ (N·s/m³)
    s0_bounds: tuple[float, float]  # projection of σ̂0 (N/m)
    s1_bounds: tuple[float, float]  # projection of σ̂1 (N·s/m)
    s_bounds: tuple[float, float]  # projection of σ̂ (N·s/m)
    start: tuple[float, float, float]  # σ̂0, σ̂1, σ̂ at start
    model: ModelParams
    friction: Friction  # shape of g(v) per direction
    track_band_m_s: float = 0.0  # > 0: adapt only while |v̂ − v_d| < this (m/s)
    freeze_band_m: float = 10e-6  # adaptation/injection frozen while |x_d| < this (m)
    lead_s: float = 1.5e-3  # ahead reference offset after t_k (s)
    preload_delay_s: float = 0.0  # F_mk0 flip delay after the zero crossing (s)
    v_eps: float = 0.0  # smoothing of |v| in h (m/s)
    preload_margin_m: float = 4e-6  # flip only once s·x̂ >= −margin (m); inf: no check
    preload_lag_s: float = 0.0  # > 0: F_mk0 term through the inverse of this actuator lag (s)
    inject_v_ref: float = 0.0  # > 0: γ0 × max(1, |v_r|/this) above this speed (m/s)
    pid: PIDParams | None = None  # set: PID(e) + m_m·ẍ_d + k_mk·x_d instead of the k·ε terms
    ramp_s: float = 0.0  # > 0: friction estimate weighted min(1, t/ramp_s) (s)
    crossing: crossing.CrossingParams | None = None  # set: the centre crossing governed


class AdaptiveState(NamedTuple):
    """Everything the controller publishes; units SI."""

    x_hat: float = 0.0  # m
    v_hat: float = 0.0  # m/s
    eps: float = 0.0  # ε (m/s)
    z0: float = 0.0  # ẑ0 (m)
    z1: float = 0.0  # ẑ1 (m)
    s0: float = 0.0  # σ̂0 (N/m)
    s1: float = 0.0  # σ̂1 (N·s/m)
    s: float = 0.0  # σ̂ (N·s/m)
    u: float = 0.0  # force demand (N)
    preload: float = 0.0  # sign of F_mk0 in force (±1; 0 before the reference first leaves 0)
    pre_f: float = 0.0  # preload factor of the last period (before the lag inversion)
    integral: float = 0.0  # ∫e dt of ``AdaptiveParams.pid`` (m·s)
    f_hat: float = 0.0  # friction estimate in u, w·(σ̂0·ẑ0 − σ̂1·h·ẑ1 + σ̂·v_r) (N)
    gov: crossing.CrossingState = crossing.CrossingState()  # the crossing plan in force


def initial_state(p: AdaptiveParams) -> AdaptiveState:
    """State at start: observers at zero, estimates at ``p.start``."""
    s0, s1, s = p.start
    return AdaptiveState(s0=s0, s1=s1, s=s)


def _clip(x: float, b: tuple[float, float]) -> float:
    return min(max(x, b[0]), b[1])


def _adapt(st: AdaptiveState, eps: float, h: float, vr: float, dt: float,
           p: AdaptiveParams) -> tuple[float, float, float]:
    """Projected gradient step of (σ̂0, σ̂1, σ̂)."""
    s0 = st.s0 - p.r0 * eps * st.z0 * dt
    s1 = st.s1 + p.r1 * eps * h * st.z1 * dt
    s = st.s - p.r2 * eps * vr * dt
    return _clip(s0, p.s0_bounds), _clip(s1, p.s1_bounds), _clip(s, p.s_bounds)


def tracking(de: float, p: AdaptiveParams) -> bool:
    """Whether the regressors are valid: |v̂ − v_d| (m/s) inside ``p.track_band_m_s``, or no band.

    The observers are driven by the reference velocity, so ẑ0, ẑ1 are the bench's bristle
    states only while the spool follows it. In a slip or a stick the gradient would fit the
    estimates to the error of a regressor that is not the bench's (docs/controller-tuning.md
    section 13: without the band σ̂1 is driven to 0 and the loop stick-slips).
    """
    return p.track_band_m_s <= 0.0 or abs(de) < p.track_band_m_s


def preload_lead(pre: float, pre_last: float, lag_s: float, period_s: float) -> float:
    """Extra preload factor that puts the F_mk0 step through the inverse of the actuator lag.

    The bench force follows the held command through a first-order lag τ: over one period
    F_end = a·F_start + (1 − a)·c, a = exp(−T/τ). Commanding c = f + a/(1 − a)·(f − f_last)
    makes the preload part of the force reach f at the end of the period in which f is
    commanded (deadbeat) instead of ~3τ later. Only the preload gets this: it is the one term of
    u that steps (2·F_mk0 at the zero crossing); τ = 0 gives 0.
    """
    if lag_s <= 0.0:
        return 0.0
    a = math.exp(-period_s / lag_s)
    return a / (1.0 - a) * (pre - pre_last)


def step(t_s: float, period_s: float, m: Meas, st: AdaptiveState,
         p: AdaptiveParams) -> tuple[float, AdaptiveState]:
    """One step: (force demand u (N), new state)."""
    gov = st.gov
    if p.crossing is not None:
        m, gov = crossing.govern(t_s, period_s, p.lead_s, m, gov, p.crossing, p.friction)
    e = m.x_hat - m.x_d
    de = m.v_hat - m.v_d
    eps = de + p.lam * e
    vr = m.v_ahead
    h = smooth_abs(vr, p.v_eps) / g(p.friction, vr)
    active = abs(m.x_d) >= p.freeze_band_m
    inj = eps if active else 0.0
    g0 = p.gamma0 * max(1.0, abs(vr) / p.inject_v_ref) if p.inject_v_ref > 0.0 else p.gamma0
    rest = crossing.rest_bristle(t_s, gov, p.crossing) if p.crossing is not None else None
    z0 = observer_step(st.z0, vr - g0 * inj, h, period_s) if rest is None else rest
    z1 = observer_step(st.z1, vr + p.gamma1 * h * inj, h, period_s)
    s0, s1, s = (_adapt(st, eps, h, vr, period_s, p) if active and tracking(de, p)
                 else (st.s0, st.s1, st.s))
    pre, held = preload_sign(m, st.preload, p.preload_delay_s, period_s, p.preload_margin_m)
    pre, held, push = crossing.preload_and_press(t_s, period_s, gov, p.crossing, (pre, held))
    cmd = pre + preload_lead(pre, st.pre_f, p.preload_lag_s, period_s)
    mod, integral = p.model, st.integral
    if p.pid is None:
        u_fb = -p.k * eps + mod.m_m * (m.a_ahead - p.lam * de) + mod.k_mk * m.x_hat
    else:
        u_fb, integral = pid_with_model(t_s, period_s, m, integral, p.pid, mod)
    w = min(1.0, t_s / p.ramp_s) if p.ramp_s > 0.0 else 1.0
    f_hat = w * (s0 * z0 - s1 * h * z1 + s * vr)
    u = u_fb + mod.F_mk0 * cmd + f_hat + push
    return u, AdaptiveState(m.x_hat, m.v_hat, eps, z0, z1, s0, s1, s, u, held, pre, integral,
                            f_hat, gov)


def scaled_start(p: AdaptiveParams, scale: float) -> AdaptiveParams:
    """``p`` with the start values and the projection bounds multiplied by ``scale``."""
    def sc(b: tuple[float, float]) -> tuple[float, float]:
        return (b[0] * scale, b[1] * scale)
    s0, s1, s = p.start
    return p._replace(start=(s0 * scale, s1 * scale, s * scale), s0_bounds=sc(p.s0_bounds),
                      s1_bounds=sc(p.s1_bounds), s_bounds=sc(p.s_bounds))
