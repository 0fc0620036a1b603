"""LuGre friction (eqs. 10-12) on the main spool and its stiff-safe backward-Euler step.

The numba kernels read their parameters from one flat float64 vector (indices below); the
fidelity modules append their own parameters after ``N_SPOOL``.

Step scheme (:func:`spool_step`), per substep h: freeze a = |v0|/g(v0) and the direction row at
the start; then x, v, z are linear and backward Euler is solved in closed form. With
c = 1/(1 + h·a): z1 = c·(z0 + h·v1) and F_f = σ0·z1 + σ1·(v1 − a·z1) + σ2·v1 = F0 + D·v1,
D = (h·σ0 + σ1)·c + σ2 > 0, so the step is unconditionally stable for any σ0 and a. At constant
velocity its fixed point is exactly z = sign(v)·g(v): the Stribeck curve (12) is reproduced.
The centring-spring preload F_mk0·sign(x) is set-valued at x = 0: the BE solution is
x1(s) = x_a − s·x_b (x_b = h·F_mk0/M > 0) and s = clip(x_a/x_b, −1, 1) solves s ∈ sign(x1);
|s| < 1 means the preload holds the spool at x = 0 exactly.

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
N_SPOOL = 20


def spool_vector(params: BenchParams, extra: int) -> np.ndarray:
    """The flat parameter vector of the spool + friction part, with ``extra`` free slots."""
    pos, neg, ms, dr = (params.friction.positive, params.friction.negative,
                        params.main_stage, params.drift)
    p = np.zeros(N_SPOOL + extra)
    p[FS_P:S2_P + 1] = pos.fs_n, pos.fc_n, pos.vs_m_s, pos.sigma2_n_s_m
    p[FS_N:S2_N + 1] = -neg.fs_n, -neg.fc_n, -neg.vs_m_s, neg.sigma2_n_s_m
    p[S0], p[S1] = pos.sigma0_n_m, pos.sigma1_n_s_m
    p[DFS:DT1 + 1] = dr.fs_scale, dr.fc_scale, dr.t_start_s, dr.t_end_s
    p[MASS:STROKE + 1] = (ms.mass_kg, ms.spring_n_m, ms.preload_n, ms.damping_n_s_m,
                          ms.area_m2, ms.stroke_m)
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
    """One BE substep of m·ẍ = force − k·x − F_mk0·sign(x) − F_f − (B + damp)·ẋ.

    Returns (x1, v1, z1, F_f, v_move): v_move = (x1 − x0)/h differs from v1 only at an end stop
    (inelastic: v1 = 0 there); hydraulics use v_move for the displaced flow.
    """
    fs, fc, vs, s2 = friction_row(p, v0, t)
    s0, s1 = p[S0], p[S1]
    a = abs(v0) / g_of_v(v0, fs, fc, vs, s0)
    c = 1.0 / (1.0 + h * a)
    f0 = (s0 - s1 * a) * c * z0
    m_h = p[MASS] / h
    big_m = m_h + p[KSPR] * h + (h * s0 + s1) * c + s2 + p[BDAMP] + damp
    r = m_h * v0 + force - p[KSPR] * x0 - f0
    xa = x0 + h * r / big_m
    xb = h * p[PRELOAD] / big_m
    s = min(1.0, max(-1.0, xa / xb)) if xb > 0.0 else (1.0 if xa > 0.0 else -1.0)
    x1 = 0.0 if abs(s) < 1.0 else xa - s * xb
    stop = p[STROKE]
    x1 = min(stop, max(-stop, x1))
    v_move = (x1 - x0) / h
    v1 = 0.0 if abs(x1) == stop else v_move
    z1 = c * (z0 + h * v_move)
    ff = s0 * z1 + s1 * (v_move - a * z1) + s2 * v_move
    return x1, v1, z1, ff, v_move


def stribeck_force(v: float, row_fs: float, row_fc: float, row_vs: float, sigma2: float) -> float:
    """Steady-state LuGre friction F_ss(v) = sign(v)·σ0·g(v) + σ2·v for one signed row (N)."""
    fs, fc, vs = abs(row_fs), abs(row_fc), abs(row_vs)
    return math.copysign(fc + (fs - fc) * math.exp(-(v / vs) ** 2), v) + sigma2 * v
