"""What every control law shares: the loop input, the LuGre shape g(v), the preload sign, TOML checks.

Conventions (docs/design.md section 3): SI units; every law outputs a main-spool force demand u (N);
the actuator map (``controller.actuator``) turns it into pilot current. The reference arrives
twice: at the sample instant t_k (for the errors) and "ahead" at t_k + 1.5·T, the middle of
the period during which the command will act (one-sample delay, see ``controller.offline``).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any, NamedTuple


class Meas(NamedTuple):
    """One loop input: measurement, estimates and reference (m, m/s, m/s²)."""

    x_m: float  # measured LVDT position (m)
    x_hat: float  # Kalman position estimate x̂ (m)
    v_hat: float  # Kalman velocity estimate v̂ (m/s)
    x_d: float  # reference position at t_k (m)
    v_d: float  # reference velocity at t_k (m/s)
    a_d: float  # reference acceleration at t_k (m/s²)
    x_ahead: float  # reference position at t_k + lead (m)
    v_ahead: float  # reference velocity at t_k + lead (m/s)
    a_ahead: float  # reference acceleration at t_k + lead (m/s²)


class ConfigError(ValueError):
    """A parameter file is invalid; the message names the file and the key."""


def number(table: dict[str, Any], key: str, src: str, *, lo: float = -math.inf,
           hi: float = math.inf, default: float | None = None) -> float:
    """table[key] as a finite float within [lo, hi], else ConfigError naming src and key."""
    if key not in table:
        if default is None:
            raise ConfigError(f"{src}: missing key {key!r}")
        return float(default)
    val = table[key]
    if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
        raise ConfigError(f"{src}: key {key!r} must be a finite number, got {val!r}")
    if not lo <= val <= hi:
        raise ConfigError(f"{src}: key {key!r} = {val!r} outside [{lo}, {hi}]")
    return float(val)


def read_toml(path: str | Path, error: type[ConfigError] = ConfigError) -> dict[str, Any]:
    """Parse a TOML file; unreadable or malformed files raise ``error`` naming the file."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise error(f"{path}: {err}") from err


def table(doc: dict[str, Any], key: str, src: str) -> dict[str, Any]:
    """doc[key] as a TOML table, else ConfigError naming src and key."""
    val = doc.get(key)
    if not isinstance(val, dict):
        raise ConfigError(f"{src}: missing table [{key}]")
    return val


def sign(x: float) -> float:
    """−1, 0 or +1."""
    return (x > 0.0) - (x < 0.0)


def preload_sign(m: Meas, held: float, delay_s: float, period_s: float,
                 margin_m: float = math.inf) -> tuple[float, float]:
    """(factor in [−1, 1] for F_mk0, new held sign): sign(x_d(t − delay)) over the command's period.

    The command computed at t_k acts over the period centred on where ``x_ahead`` was taken,
    t_k + lead (the loop's ``lead_s``: 1.5 T when it acts over [t_k + T, t_k + 2T], the
    default one-period delay; the bench's command delay + T/2 in general). The reference is
    extrapolated linearly and delayed by delay_s, so F_mk0
    flips delay_s after the reference crosses zero, never before; the period in which the
    flip falls gets the time-average of the two signs (what a flip at that instant would
    give through the amplifier's zero-order hold). The flip also waits until the spool
    estimate x̂ is within margin_m of zero or past it (a lagging spool must not be launched).
    ``held`` is the sign in force before (±1, or 0 before x_d first leaves 0); it stays when
    x_d ≡ 0.
    """
    x0 = m.x_ahead - m.v_ahead * (delay_s + 0.5 * period_s)
    x1 = x0 + m.v_ahead * period_s
    s0, s1 = sign(x0), sign(x1)
    if s1 == 0.0 or s1 == held:
        return held, held
    if s1 * m.x_hat < -margin_m:  # the spool has not reached the centre yet
        return held, held
    if s0 == s1:
        return s1, s1
    f = abs(x1) / (abs(x0) + abs(x1))  # fraction of the period after the (delayed) crossing
    return held * (1.0 - f) + s1 * f, held


def smoothstep(s: float) -> tuple[float, float, float]:
    """Quintic 0→1 on s ∈ [0, 1] and its first two derivatives in s."""
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0, 0.0
    return (s**3 * (10 - 15 * s + 6 * s * s), 30 * s * s * (1 - s) ** 2,
            60 * s * (1 - s) * (1 - 2 * s))


def smooth_abs(v: float, eps: float) -> float:
    """|v| smoothed near zero: √(v² + ε²) − ε (m/s); ε = 0 gives |v|."""
    return math.sqrt(v * v + eps * eps) - eps if eps > 0.0 else abs(v)


class ModelParams(NamedTuple):
    """Main-stage design model (14): mass, centring spring, preload (SI)."""

    m_m: float  # main spool mass (kg)
    k_mk: float  # centring-spring stiffness (N/m)
    F_mk0: float  # centring-spring preload (N)


def observer_step(z: float, drive: float, h: float, dt_s: float) -> float:
    """Exact update of ż = drive − h·z over dt with drive and h held (z in m, h in 1/s)."""
    a = h * dt_s
    if a < 1e-9:
        return z + drive * dt_s
    decay = math.exp(-a)
    return z * decay + drive * (1.0 - decay) / h
