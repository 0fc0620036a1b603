"""LuGre friction (eqs. 10-12) on the main spool and its stiff-safe θ-method step.

The numba kernels read their parameters from one flat float64 vector (indices below); the
fidelity modules append their own parameters after ``N_SPOOL``.

Step scheme (:func:`spool_step`), per substep h: freeze a = |v|/g(v) and the direction row at a
velocity v (θ = 1, backward Euler: v0; θ = ½, trapezoidal: the mean velocity of a first solution
with v0, which keeps the step second order); then x, v, z are linear and the θ-method is solved
in closed form in the mean velocity v̄ = (x1 − x0)/h = (1 − θ)·v0 + θ·v1. With
c = 1/(1 + θ·h·a): z1 = c·(z0·(1 − (1 − θ)·h·a) + h·v̄), and the step's mean friction
F̄_f = σ0·z̄ + σ1·(z1 − z0)/h + σ2·v̄ = c·(σ0 − σ1·a)·z0 + D·v̄, D = (θ·h·σ0 + σ1)·c + σ2 > 0, so
the step is unconditionally stable for any σ0 and a (A-stable for θ ≥ ½). At constant velocity
its fixed point is exactly z = sign(v)·g(v): the Stribeck curve (12) is reproduced.

Backward Euler damps the presliding mode (ω = √((k_mk + σ0)/m_m) ≈ 3.5·10³ rad/s) by about
ω·h/2 ≈ 0.17 on top of the bristle's ξ = 0.7 at 10 kHz, which biased the step-response σ1 by
+11 % and made the sweep's sliding look steadier than it is; the trapezoidal rule adds no damping.
Against a 2 MHz reference (open-loop kicks and a force sine, 0.54 mm travel) the 10 kHz
trapezoidal step is off by 0.48 µm at most, backward Euler by 8.5 µm (0.93 µm at 100 kHz);
``tests/sim/test_sim_kernels.py`` keeps that check.
The centring-spring preload F_mk0·sign(x) is set-valued at x = 0 and taken implicitly at the
step's end: x1(s) = x_a − s·x_b (x_b = h·F_mk0/M > 0) and s = clip(x_a/x_b, −1, 1) solves
s ∈ sign(x1); |s| < 1 means the preload holds the spool at x = 0 exactly, and then v1 = 0 (as at
an end stop: the trapezoidal rule would otherwise bounce v between ±v0 while x stays 0).

Caching caveat (numba): a cached kernel in main_stage.py / two_stage.py is not invalidated when
this file changes (callee or index constants); tests/sim/test_sim_kernels.py detects a stale
cache. Fix: delete daq/sim/__pycache__/*.nbi and *.nbc.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .params import BenchParams

# friction rows (magnitudes), drift, main-spool mechanics
FS_P, FC_P, VS_P, S2_P, FS_N, FC_N, VS_N, S2_N = range(8)
S0, S1, DFS, DFC, DT0, DT1 = range(8, 14)
MASS, KSPR, PRELOAD, BDAMP, AREA, STROKE = range(14, 20)
THETA = 20  # the step's θ: 1 backward Euler, 0.5 trapezoidal
N_SPOOL = 21


def spool_vector(params: BenchParams, extra: int, theta: float) -> np.ndarray:
    """The flat parameter vector of the spool + friction part, stepped with ``theta``, with
    ``extra`` free slots."""
    pos, neg, ms, dr = (params.friction.positive, params.friction.negative,
                        params.main_stage, params.drift)
    p = np.zeros(N_SPOOL + extra)
    p[FS_P:S2_P + 1] = pos.fs_n, pos.fc_n, pos.vs_m_s, pos.sigma2_n_s_m
    p[FS_N:S2_N + 1] = -neg.fs_n, -neg.fc_n, -neg.vs_m_s, neg.sigma2_n_s_m
    p[S0], p[S1] = pos.sigma0_n_m, pos.sigma1_n_s_m
    p[DFS:DT1 + 1] = dr.fs_scale, dr.fc_scale, dr.t_start_s, dr.t_end_s
    p[MASS:STROKE + 1] = (ms.mass_kg, ms.spring_n_m, ms.preload_n, ms.damping_n_s_m,
                          ms.area_m2, ms.stroke_m)
    p[THETA] = theta
    return p


@njit(cache=True)
def drift_factor(t: float, scale: float, t0: float, t1: float) -> float:
    """1 before t0, linear ramp to ``scale`` at t1, ``scale`` after (a step if t0 == t1)."""
    if t < t0:
        return 1.0
    if t >= t1:
        return scale
    return 1.0 + (scale - 1.0) * (t - t0) / (t1 - t0)


@njit(cache=True)
def friction_row(p: np.ndarray, v: float, t: float) -> tuple[float, float, float, float]:
    """(|F_s|, |F_c|, |v_s|, σ2) for the direction of ``v`` (v >= 0: positive row), drifted."""
    k = FS_P if v >= 0.0 else FS_N
    fs = p[k] * drift_factor(t, p[DFS], p[DT0], p[DT1])
    fc = p[k + 1] * drift_factor(t, p[DFC], p[DT0], p[DT1])
    return fs, fc, p[k + 2], p[k + 3]


@njit(cache=True)
def g_of_v(v: float, fs: float, fc: float, vs: float, s0: float) -> float:
    """g(v) of eq. (12) from magnitudes (m)."""
    return (fc + (fs - fc) * math.exp(-(v / vs) ** 2)) / s0


@njit(cache=True)
def spool_step(p: np.ndarray, t: float, x0: float, v0: float, z0: float, force: float,
               damp: float, h: float) -> tuple[float, float, float, float, float]:
    """One θ-method substep of m·ẍ = force − k·x − F_mk0·sign(x) − F_f − (B + damp)·ẋ,
    ``force`` being the step's mean drive (N).

    Returns (x1, v1, z1, F_f1, v̄): F_f1 is the friction at the step's end; v̄ = (x1 − x0)/h is
    the step's mean velocity, which hydraulics use for the displaced flow (v1 = 0 at an end stop
    (inelastic) or while the preload holds the spool at x = 0). For θ < 1 the step is solved
    twice, the second time with a and the direction row at the first solution's mean velocity.
    """
    v_row = v0
    for _ in range(1 if p[THETA] == 1.0 else 2):
        fs, fc, vs, s2 = friction_row(p, v_row, t)
        a = abs(v_row) / g_of_v(v_row, fs, fc, vs, p[S0])
        x1, v1, z1, ff, v_mean = _solve(p, x0, v0, z0, force, damp, h, a, s2)
        v_row = v_mean
    return x1, v1, z1, ff, v_mean


@njit(cache=True)
def _solve(p: np.ndarray, x0: float, v0: float, z0: float, force: float, damp: float, h: float,
           a: float, s2: float) -> tuple[float, float, float, float, float]:
    """:func:`spool_step` with a (1/s) and the row's σ2 frozen (module docstring)."""
    s0, s1, th = p[S0], p[S1], p[THETA]
    c = 1.0 / (1.0 + th * h * a)
    f0 = (s0 - s1 * a) * c * z0
    m_h = p[MASS] / (th * h)
    big_m = m_h + p[KSPR] * th * h + (th * h * s0 + s1) * c + s2 + p[BDAMP] + damp
    r = m_h * v0 + force - p[KSPR] * x0 - f0
    xa = x0 + h * r / big_m
    xb = h * p[PRELOAD] / big_m
    s = min(1.0, max(-1.0, xa / xb)) if xb > 0.0 else (1.0 if xa > 0.0 else -1.0)
    held = abs(s) < 1.0
    x1 = 0.0 if held else xa - s * xb
    stop = p[STROKE]
    x1 = min(stop, max(-stop, x1))
    v_mean = (x1 - x0) / h
    v1 = 0.0 if held or abs(x1) == stop else (v_mean - (1.0 - th) * v0) / th
    z1 = c * (z0 * (1.0 - (1.0 - th) * h * a) + h * v_mean)
    ff = s0 * z1 + s1 * (v1 - a * z1) + s2 * v1
    return x1, v1, z1, ff, v_mean


def stribeck_force(v: float, row_fs: float, row_fc: float, row_vs: float, sigma2: float) -> float:
    """Steady-state LuGre friction F_ss(v) = sign(v)·σ0·g(v) + σ2·v for one signed row (N)."""
    fs, fc, vs = abs(row_fs), abs(row_fc), abs(row_vs)
    return math.copysign(fc + (fs - fc) * math.exp(-(v / vs) ** 2), v) + sigma2 * v
