"""Actuator maps: main-spool force demand (N) → pilot-current command (A), per bench fidelity.

Main-stage fidelity (design model): the bench applies F = lag(k_f·deadzone(i)); the map is the
static inverse i = F/k_f + sign(F)·i_dz, clamped to ±i_max (the lag is not inverted).

Two-stage fidelity: the force on the main spool is A_m·p_L, p_L = p_A − p_B, built by the
pilot's flow into the main-stage chambers (eqs. 5, 6). The map is a pressure loop: the demand
p_L* = F/A_m is tracked by a PI on the measured p_L feeding the pilot current, with the pilot
overlap's current equivalent added as dead-zone compensation, i = k_p·Δp + (k_p/T_i)∫Δp dt +
sign(·)·i_dz. Loop bandwidth ≈ k_p·(k_e/2k_pk)·k_q·4β_e/V_t (docs/controller-tuning.md).

Every map has the same pure signature ``(force_n, p_l_pa, period_s, state, params) → (i, state)``.
"""

from __future__ import annotations

import math
from typing import Any, Callable, NamedTuple

from valvebench.controller.laws.common import sign


MapStep = Callable[[float, float, float, Any, Any], tuple[float, Any]]


class Actuator(NamedTuple):
    """An actuator map: its pure step function, parameters and initial state."""

    step: MapStep
    params: Any
    initial: Any


class MainStageMap(NamedTuple):
    """Inverse of F = k_f·deadzone(i)."""

    k_f: float  # force per current (N/A)
    dead_zone_a: float  # pilot overlap in current (A)
    current_limit_a: float  # amplifier saturation (A)


class TwoStageMap(NamedTuple):
    """PI pressure loop on p_L = p_A − p_B."""

    area_m2: float  # A_m (m²)
    k_p: float  # proportional gain (A/Pa)
    T_i: float  # integration time (s); inf = P only
    dead_zone_a: float  # pilot overlap in current, 2·k_pk·x_piv/k_e (A)
    current_limit_a: float  # amplifier saturation (A)


class MapState(NamedTuple):
    """Integral of the pressure error (Pa·s) and the last current (A)."""

    integral: float = 0.0
    current_a: float = 0.0


def _clamp(i: float, lim: float) -> float:
    return min(max(i, -lim), lim)


def main_stage_current(force_n: float, p_l_pa: float, period_s: float, s: MapState,
                       p: MainStageMap) -> tuple[float, MapState]:
    """i = F/k_f + sign(F)·i_dz, clamped (A); p_l_pa and period_s unused."""
    i = _clamp(force_n / p.k_f + sign(force_n) * p.dead_zone_a, p.current_limit_a)
    return i, MapState(0.0, i)


def applied_force(current_a: float, p: MainStageMap) -> float:
    """The main-stage force (N) a held current (A) settles to: k_f·deadzone(i), the bench's
    model of the main-stage fidelity (the inverse of :func:`main_stage_current`)."""
    return sign(current_a) * p.k_f * max(abs(current_a) - p.dead_zone_a, 0.0)


def two_stage_current(force_n: float, p_l_pa: float, period_s: float, s: MapState,
                      p: TwoStageMap) -> tuple[float, MapState]:
    """PI on p_L* − p_L (Pa) plus overlap compensation, clamped (A); anti-windup by clamping."""
    err = force_n / p.area_m2 - p_l_pa
    integral = s.integral
    if math.isfinite(p.T_i):
        integral += err * period_s
        lim = p.current_limit_a * p.T_i / p.k_p
        integral = min(max(integral, -lim), lim)
    core = p.k_p * (err + (integral / p.T_i if math.isfinite(p.T_i) else 0.0))
    i = _clamp(core + sign(core) * p.dead_zone_a, p.current_limit_a)
    return i, MapState(integral, i)
