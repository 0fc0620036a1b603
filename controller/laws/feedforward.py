"""PID + fixed LuGre feed-forward (the paper's comparison law).

u = PID(e) + m_m·ẍ_d + k_mk·x_d + F_mk0·sign(x_d) + F̂_f, where F̂_f = σ0·z + σ1·ż + σ2·v_d is
the LuGre model with the given (identified, fixed) parameters driven by the desired velocity
v_d at t_k + lead, ż = v_d − h·z, h = |v_d|/g(v_d) (per direction, exact update). All
feed-forward terms use the reference ahead (the command acts one period later).
"""

from __future__ import annotations

from typing import NamedTuple

from valvebench.controller.laws import crossing, pid
from valvebench.controller.laws.common import (Meas, ModelParams, observer_step, preload_sign,
                                               smooth_abs)
from valvebench.controller.laws.friction import Friction, g


class FFParams(NamedTuple):
    """PID gains, model and fixed friction parameters."""

    pid: pid.PIDParams
    model: ModelParams
    friction: Friction
    lead_s: float = 1.5e-3  # where the ahead reference is taken, after t_k (s)
    preload_delay_s: float = 0.0  # F_mk0 flips this long after x_d crosses zero (s)
    v_eps: float = 0.0  # smoothing of |v| in h (m/s)
    preload_margin_m: float = 4e-6  # flip only once s·x̂ >= −margin (m); inf: no check
    crossing: crossing.CrossingParams | None = None  # set: the centre crossing governed


class FFState(NamedTuple):
    """PID integral, model bristle state z (m), held preload sign, last output u (N) and its
    friction term F̂_f (N)."""

    integral: float = 0.0
    z: float = 0.0
    preload: float = 0.0
    u: float = 0.0
    f_hat: float = 0.0
    gov: crossing.CrossingState = crossing.CrossingState()  # the crossing plan in force


def lugre_ff(z: float, v: float, fr: Friction, v_eps: float, dt_s: float) -> tuple[float, float]:
    """(F_f (N), new z (m)) of the fixed LuGre model driven by velocity v (m/s)."""
    d = fr.positive if v >= 0.0 else fr.negative
    h = smooth_abs(v, v_eps) / g(fr, v)
    z = observer_step(z, v, h, dt_s)
    return d.sigma0 * z + d.sigma1 * (v - h * z) + d.sigma2 * v, z


def pid_with_model(t_s: float, period_s: float, m: Meas, integral: float, p: pid.PIDParams,
                   mod: ModelParams) -> tuple[float, float]:
    """(PID(e) + m_m·ẍ_d + k_mk·x_d (N), new ∫e dt (m·s)): the feedback and the model's
    inertia and spring feed-forward, reference taken ahead; preload and friction excluded."""
    u_pid, integral = pid.pid_force(t_s, period_s, m, integral, p)
    return u_pid + mod.m_m * m.a_ahead + mod.k_mk * m.x_ahead, integral


def step(t_s: float, period_s: float, m: Meas, s: FFState,
         p: FFParams) -> tuple[float, FFState]:
    """One step: (force demand u (N), new state)."""
    gov = s.gov
    if p.crossing is not None:
        m, gov = crossing.govern(t_s, period_s, p.lead_s, m, gov, p.crossing, p.friction)
    u_fb, integral = pid_with_model(t_s, period_s, m, s.integral, p.pid, p.model)
    rest = crossing.rest_bristle(t_s, gov, p.crossing) if p.crossing is not None else None
    f_f, z = lugre_ff(s.z if rest is None else rest, m.v_ahead, p.friction, p.v_eps, period_s)
    pre, held = preload_sign(m, s.preload, p.preload_delay_s, period_s, p.preload_margin_m)
    pre, held, push = crossing.preload_and_press(t_s, period_s, gov, p.crossing, (pre, held))
    u = u_fb + p.model.F_mk0 * pre + f_f + push
    return u, FFState(integral, z, held, u, f_f, gov)
