"""Offline closed loop: plant + estimator + law + actuator map in one process, no zenoh.

Timing, as in the cross-process deployment: at sample k (bench time t_k) the controller reads
the measurement, updates the Kalman filter and computes the command; that command is applied
during period k+1, i.e. over [t_{k+1}, t_{k+2}]. During period k the plant holds the command
of sample k−1 (zero before the first). The feed-forward reference is therefore evaluated
``lead_s`` = 1.5 periods ahead of t_k, the middle of the period in which it acts.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import numpy as np

from controller import estimator as kf
from controller.laws import Law
from controller.laws.common import Meas
from controller.profiles import Profile

MapStep = Callable[[float, float, float, Any, Any], tuple[float, Any]]


class Actuator(NamedTuple):
    """An actuator map step function with its parameters and initial state."""

    step: MapStep
    params: Any
    initial: Any


class Result(NamedTuple):
    """Per-period arrays (SI); ``state`` holds one array per field of the law's state."""

    t: np.ndarray
    x_ref: np.ndarray
    x_meas: np.ndarray
    x_true: np.ndarray
    v_true: np.ndarray
    x_hat: np.ndarray
    v_hat: np.ndarray
    var_v: np.ndarray
    u: np.ndarray
    current: np.ndarray
    state: dict[str, np.ndarray]


def _meas(s: kf.KFState, x_m: float, profile: Profile, t: float, lead: float) -> Meas:
    xd, vd, ad = profile.sample(t)
    xa, va, aa = profile.sample(t + lead)
    return Meas(x_m, s.x, s.v, xd, vd, ad, xa, va, aa)


def simulate(plant: Any, law: Law, profile: Profile, actuator: Actuator, est: kf.EstimatorParams,
             *, period_s: float = 1e-3, duration_s: float | None = None,
             lead_s: float = 1.5e-3) -> Result:
    """Run the loop for the profile's duration (or ``duration_s``) at ``period_s`` (s).

    The plant's noise seed is the plant's own (``make_plant(params, seed)``); everything here
    is deterministic given the plant.
    """
    n = int(round((duration_s or profile.duration_s) / period_s))
    rows = np.empty((n, 10))
    states: list[tuple] = []
    ls, ss, a_state = law.initial, None, actuator.initial
    applied = 0.0
    for k in range(n):
        m, tr = plant.measure(), plant.truth()
        ss = (kf.initial_state(m.t_s, m.position_m, est.r_m2) if ss is None
              else kf.step(ss, m.t_s, m.position_m, est.q, est.r_m2))
        meas = _meas(ss, m.position_m, profile, m.t_s, lead_s)
        u, ls = law.step(m.t_s, period_s, meas, ls, law.params)
        i, a_state = actuator.step(u, m.p_a_pa - m.p_b_pa, period_s, a_state, actuator.params)
        plant.step(applied, True, period_s)  # period k: command of sample k-1
        applied = i
        rows[k] = (m.t_s, meas.x_d, m.position_m, tr.position_m, tr.velocity_m_s, ss.x, ss.v,
                   ss.p22, u, i)
        states.append(ls)
    cols = rows.T
    fields = type(ls)._fields
    st = {f: np.array([getattr(s, f) for s in states]) for f in fields}
    return Result(*cols, state=st)


def error_band(r: Result, t_from_s: float = 2.0, true: bool = True) -> tuple[float, float]:
    """[min, max] of e = x − x_ref (m) after t_from_s; true position by default."""
    sel = r.t >= t_from_s
    e = (r.x_true if true else r.x_meas)[sel] - r.x_ref[sel]
    return float(e.min()), float(e.max())
