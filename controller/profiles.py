"""Reference profiles from a TOML test profile: each gives (x_d (m), v_d (m/s), a_d (m/s²)) at t (s).

File format (SI)::

    [profile]
    kind = "sine"          # sine | triangle | steps | multisine | ramps | sweep
    duration_s = 40.0      # after it the reference holds its last position at rest
                           # (optional for sweep: default its natural length)
    ramp_in_s = 1.0        # smooth start: the shape is multiplied by a quintic 0→1 window
    ramp_in_max_speed_m_s = 2.5e-3  # optional: the window lasts longer than ramp_in_s where
                           # the windowed reference would move faster than this (m/s)
    # kind-specific keys, see the ``_build_*`` functions

Errors are :class:`ProfileError` (a ValueError) naming the file and the key.
"""

from __future__ import annotations

import bisect
import math
import random
from pathlib import Path
from typing import Any, Callable, NamedTuple

from valvebench.controller.laws.common import ConfigError, number, read_toml, smoothstep, table

Shape = Callable[[float], tuple[float, float, float]]


class ProfileError(ConfigError):
    """Invalid test profile; the message names the file and the key."""


class Profile(NamedTuple):
    """A reference: shape(t), ramp-in window and duration (s)."""

    shape: Shape
    duration_s: float
    ramp_in_s: float
    name: str = ""

    def sample(self, t_s: float) -> tuple[float, float, float]:
        """(x_d, v_d, a_d) at t (s); at rest at the final position after the duration."""
        if t_s >= self.duration_s:
            return self.sample_raw(self.duration_s)[0], 0.0, 0.0
        return self.sample_raw(t_s)

    def sample_raw(self, t_s: float) -> tuple[float, float, float]:
        x, v, a = self.shape(max(t_s, 0.0))
        if self.ramp_in_s <= 0.0 or t_s >= self.ramp_in_s:
            return x, v, a
        T = self.ramp_in_s
        w, dw, ddw = smoothstep(t_s / T)
        return w * x, w * v + dw / T * x, w * a + 2 * dw / T * v + ddw / T**2 * x


#: a run that starts with the spool this far from the profile's start gets a bumpless start
#: (20 LVDT noise RMS: a fresh bench never does, so its runs are unchanged)
START_TOLERANCE_M = 20e-6
START_SPEED_M_S = 2.5e-3  # the bumpless start's peak speed: the paper sine's own, 2.36 mm/s
START_MIN_S = 0.1  # and its shortest duration (s)


class StartBlend(NamedTuple):
    """A reference that starts where the spool is: the offset from the profile's start (m)
    fades out with the quintic smoothstep over ``duration_s`` (s)."""

    offset_m: float
    duration_s: float

    def sample(self, t_s: float) -> tuple[float, float, float]:
        """(Δx, Δv, Δa) to add to the profile's (x_d, v_d, a_d) at t (s)."""
        T = self.duration_s
        w, dw, ddw = smoothstep(t_s / T)
        return self.offset_m * (1.0 - w), -self.offset_m * dw / T, -self.offset_m * ddw / T**2


def bumpless_start(profile: Profile, x_m: float) -> StartBlend | None:
    """The blend from the spool's position ``x_m`` (m) at a run's start into ``profile``, or None
    within :data:`START_TOLERANCE_M`. A spool left off centre by a run before (the centring
    springs do not overcome the stiction near the centre) would otherwise start the run with a
    step, which the stiff PID answers with a saturated limit cycle (docs/controller-tuning.md
    section 20); the blend moves at most at :data:`START_SPEED_M_S`."""
    offset = x_m - profile.sample(0.0)[0]
    if abs(offset) <= START_TOLERANCE_M:
        return None
    return StartBlend(offset, max(START_MIN_S, 1.875 * abs(offset) / START_SPEED_M_S))


def sine(amplitude_m: float, period_s: float, phase_rad: float = 0.0) -> Shape:
    """x = A·sin(ωt + φ); the paper's reference is A = 7.5 mm, period 20 s."""
    w = 2 * math.pi / period_s

    def f(t: float) -> tuple[float, float, float]:
        s, c = math.sin(w * t + phase_rad), math.cos(w * t + phase_rad)
        return amplitude_m * s, amplitude_m * w * c, -amplitude_m * w * w * s
    return f


def multisine(components: list[tuple[float, float, float]]) -> Shape:
    """Sum of (amplitude (m), frequency (Hz), phase (rad)) sines."""
    parts = [sine(a, 1.0 / f, ph) for a, f, ph in components]

    def f(t: float) -> tuple[float, float, float]:
        xs = [p(t) for p in parts]
        return sum(x[0] for x in xs), sum(x[1] for x in xs), sum(x[2] for x in xs)
    return f


def back_and_forth(amplitude_m: float, speed_m_s: float, accel_m_s2: float) -> Shape:
    """Between ±A at constant speed, reversing with constant acceleration; starts at 0 upwards."""
    t_acc = speed_m_s / accel_m_s2
    t_cruise = (2 * amplitude_m - speed_m_s * t_acc) / speed_m_s
    if t_cruise < 0:
        raise ValueError("accel too low for the amplitude and speed")
    half = 2 * t_acc + t_cruise

    def up(tau: float) -> tuple[float, float, float]:
        """Half cycle from −A (at rest) to +A (at rest)."""
        if tau < t_acc:
            return -amplitude_m + 0.5 * accel_m_s2 * tau**2, accel_m_s2 * tau, accel_m_s2
        if tau < t_acc + t_cruise:
            x0 = -amplitude_m + 0.5 * speed_m_s * t_acc
            return x0 + speed_m_s * (tau - t_acc), speed_m_s, 0.0
        r = half - tau
        return amplitude_m - 0.5 * accel_m_s2 * r**2, accel_m_s2 * r, -accel_m_s2

    def f(t: float) -> tuple[float, float, float]:
        tau = (t + half / 2) % (2 * half)
        if tau < half:
            return up(tau)
        x, v, a = up(tau - half)
        return -x, -v, -a
    return f


def steps(levels: list[tuple[float, ...]], rise_s: float) -> Shape:
    """Steps (time s, level m[, rise s]): each a quintic transition lasting its own rise time
    or ``rise_s`` (s); a rise time of 0 is a jump."""
    pts = sorted((row[0], row[1], row[2] if len(row) > 2 else rise_s) for row in levels)

    def f(t: float) -> tuple[float, float, float]:
        x, v, a, prev = 0.0, 0.0, 0.0, 0.0
        for t0, lvl, rise in pts:
            if t < t0:
                break
            w, dw, ddw = smoothstep((t - t0) / rise) if rise > 0 else (1.0, 0.0, 0.0)
            d = lvl - prev
            x, v, a = prev + d * w, d * dw / max(rise, 1e-12), d * ddw / max(rise, 1e-12) ** 2
            prev = lvl
        return x, v, a
    return f


class Piece(NamedTuple):
    """Constant acceleration from (t0, x0, v0): x = x0 + v0·τ + a·τ²/2, τ = t − t0 (SI)."""

    t0: float
    x0: float
    v0: float
    a: float


def piecewise(pieces: list[Piece]) -> Shape:
    """The shape made of consecutive constant-acceleration pieces (the last one lasts)."""
    starts = [p.t0 for p in pieces]

    def f(t: float) -> tuple[float, float, float]:
        p = pieces[max(0, bisect.bisect_right(starts, t) - 1)]
        tau = t - p.t0
        return p.x0 + p.v0 * tau + 0.5 * p.a * tau * tau, p.v0 + p.a * tau, p.a
    return f


def _move(pieces: list[Piece], t: float, x: float, target: float, speed: float,
          accel: float, dwell: float) -> tuple[float, float]:
    """Append a rest-to-rest move x → target (m) at ``speed`` (m/s), accelerating at ``accel``
    (m/s², raised so that speeding up and slowing down take at most 20 % of the distance),
    then ``dwell`` s at rest. Returns the (t, x) where it ends."""
    dist, s = abs(target - x), math.copysign(1.0, target - x)
    a = max(accel, speed * speed / (0.2 * dist))
    t_acc = speed / a
    t_cruise = dist / speed - t_acc
    x_acc = 0.5 * speed * t_acc
    pieces += [Piece(t, x, 0.0, s * a), Piece(t + t_acc, x + s * x_acc, s * speed, 0.0),
               Piece(t + t_acc + t_cruise, target - s * x_acc, s * speed, -s * a),
               Piece(t + 2 * t_acc + t_cruise, target, 0.0, 0.0)]
    return t + 2 * t_acc + t_cruise + dwell, target


def speed_sweep(speeds_m_s: list[float], low_m: float, high_m: float, accel_m_s2: float,
                cruise_s: float, dwell_s: float) -> tuple[Shape, float]:
    """Constant-velocity runs for friction identification (docs/design.md section 5), and their length (s).

    After ``dwell_s`` at rest at 0 the spool goes to ``low_m``; then for each speed, in the order given, it
    runs up and back down between ``low_m`` and at most ``high_m`` (one side of the centre, so
    the preload's sign never flips), repeating the pair until each direction has had about
    ``cruise_s`` of constant velocity. Slow speeds travel only what ``cruise_s`` needs.
    """
    span = high_m - low_m
    pieces = [Piece(0.0, 0.0, 0.0, 0.0)]  # at rest for dwell_s first
    t, x = _move(pieces, dwell_s, 0.0, low_m, min(speeds_m_s), accel_m_s2, dwell_s)
    for v in speeds_m_s:
        travel = min(span, 1.25 * v * cruise_s)
        for _ in range(max(1, math.ceil(v * cruise_s / (0.8 * travel)))):
            t, x = _move(pieces, t, x, low_m + travel, v, accel_m_s2, dwell_s)
            t, x = _move(pieces, t, x, low_m, v, accel_m_s2, dwell_s)
    return piecewise(pieces), t


def _sweep(tab: dict, src: str) -> tuple[Shape, float]:
    n = lambda k, **kw: number(tab, k, src, **kw)  # noqa: E731
    speeds = tab.get("speeds_m_s")
    if (not isinstance(speeds, list) or not speeds
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                       and math.isfinite(v) and v > 0 for v in speeds)):
        raise ProfileError(f"{src}: key profile.speeds_m_s must be a non-empty list of "
                           "speeds > 0 (m/s)")
    low = n("low_m")
    high = n("high_m", lo=low + 1e-6)
    return speed_sweep([float(v) for v in speeds], low, high, n("accel_m_s2", lo=1e-9),
                       n("cruise_s", lo=1e-3), n("dwell_s", lo=0.0, default=0.3))


def _pairs(tab: dict, key: str, src: str, width: int,
           optional: int = 0) -> list[tuple[float, ...]]:
    """tab[key] as rows of ``width`` finite numbers (or up to ``optional`` more)."""
    rows = tab.get(key)
    if not isinstance(rows, list) or not rows:
        raise ProfileError(f"{src}: key profile.{key} must be a non-empty list")
    out = []
    for i, row in enumerate(rows):
        if (not isinstance(row, list) or not width <= len(row) <= width + optional
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           and math.isfinite(v) for v in row)):
            count = f"{width} to {width + optional}" if optional else str(width)
            raise ProfileError(f"{src}: key profile.{key}[{i}] must be {count} finite numbers")
        out.append(tuple(float(v) for v in row))
    return out


def _kicks(tab: Any, levels: list[tuple[float, ...]], src: str) -> list[tuple[float, ...]]:
    """``[profile.kicks]`` as step rows: ``count`` jumps (rise 0) alternately to the level
    in force at ``start_s`` + and − ``size_m``, one every ``hold_s``, then back to it."""
    if not isinstance(tab, dict):
        raise ProfileError(f"{src}: key profile.kicks must be a table")
    n = lambda k, **kw: number(tab, k, src, **kw)  # noqa: E731
    try:
        start, hold, size = n("start_s", lo=0.0), n("hold_s", lo=1e-6), n("size_m", lo=0.0)
        count = int(n("count", lo=1, hi=100_000))
    except ConfigError as err:
        raise ProfileError(str(err).replace("key '", "key 'profile.kicks.")) from err
    base = max(((row[0], row[1]) for row in levels if row[0] <= start), default=(0.0, 0.0))[1]
    rows: list[tuple[float, ...]] = [
        (start + k * hold, base + (size if k % 2 == 0 else -size), 0.0) for k in range(count)]
    return rows + [(start + count * hold, base, 0.0)]


def _phase(tab: dict, src: str, seed: int | None) -> float:
    rnd = tab.get("random_phase", False)
    if not isinstance(rnd, bool):
        raise ProfileError(f"{src}: key profile.random_phase must be true or false")
    if rnd:
        return random.Random(seed).uniform(0.0, 2 * math.pi)
    return number(tab, "phase_rad", src, default=0.0)


def _shape(kind: str, tab: dict, src: str, seed: int | None) -> Shape:
    n = lambda k, **kw: number(tab, f"{k}", src, **kw)  # noqa: E731
    if kind == "sine":
        return sine(n("amplitude_m", lo=0), n("period_s", lo=1e-6), _phase(tab, src, seed))
    if kind == "multisine":
        comps = _pairs(tab, "components", src, 3)
        if any(c[1] <= 0 for c in comps):
            raise ProfileError(f"{src}: key profile.components: frequencies must be > 0")
        return multisine([(a, f, ph) for a, f, ph in comps])
    if kind in ("triangle", "ramps"):
        amp = n("amplitude_m", lo=1e-9)
        speed = 4 * amp / n("period_s", lo=1e-6) if kind == "triangle" else n("speed_m_s", lo=1e-12)
        acc = n("accel_m_s2", lo=1e-12, default=speed**2 / (0.05 * amp))
        if speed * speed / acc > 2 * amp:
            raise ProfileError(f"{src}: key profile.accel_m_s2 too low for amplitude and speed")
        return back_and_forth(amp, speed, acc)
    if kind == "steps":
        levels = _pairs(tab, "levels", src, 2, optional=1)
        if any(row[2] < 0.0 for row in levels if len(row) > 2):
            raise ProfileError(f"{src}: key profile.levels: a rise time is negative")
        if "kicks" in tab:
            levels += _kicks(tab["kicks"], levels, src)
        return steps(levels, n("rise_s", lo=0, default=0.0))
    raise ProfileError(f"{src}: key profile.kind = {kind!r} unknown")


def load_profile(path: str | Path, seed: int | None = None) -> Profile:
    """Read a test profile; ``seed`` draws the phase when ``random_phase = true``."""
    src = str(path)
    tab = table(read_toml(path, ProfileError), "profile", src)
    kind = tab.get("kind")
    if not isinstance(kind, str):
        raise ProfileError(f"{src}: key profile.kind missing or not a string")
    try:
        shape, natural = _sweep(tab, src) if kind == "sweep" else (_shape(kind, tab, src, seed),
                                                                    None)
        dur = number(tab, "duration_s", src, lo=0.0, default=natural)
        ramp = number(tab, "ramp_in_s", src, lo=0.0, default=0.0)
        if "ramp_in_max_speed_m_s" in tab:
            ramp = ramp_in_within(shape, ramp, number(tab, "ramp_in_max_speed_m_s", src, lo=0.0),
                                  dur, src)
    except ProfileError:
        raise
    except ConfigError as err:
        raise ProfileError(str(err).replace("key '", "key 'profile.")) from err
    return Profile(shape, dur, ramp, tab.get("name", Path(src).stem))


RAMP_IN_STEP_S = 0.1  # the ramp-in is lengthened in steps of this (s)
RAMP_IN_SAMPLES = 500  # its speed is checked at this many points of the window


def ramp_in_speed(shape: Shape, ramp_in_s: float) -> float:
    """The windowed reference's largest speed (m/s) over a ramp-in of ``ramp_in_s`` (s), at
    :data:`RAMP_IN_SAMPLES` points."""
    windowed = Profile(shape, math.inf, ramp_in_s)
    return max(abs(windowed.sample_raw(ramp_in_s * i / RAMP_IN_SAMPLES)[1])
               for i in range(RAMP_IN_SAMPLES + 1))


def ramp_in_within(shape: Shape, ramp_in_s: float, max_speed_m_s: float,
                   duration_s: float, src: str) -> float:
    """The shortest ramp-in (s) of at least ``ramp_in_s``, lengthened by :data:`RAMP_IN_STEP_S`,
    whose reference moves no faster than ``max_speed_m_s`` (m/s).

    A shape that starts away from the centre adds (dw/dt)·x to the window's speed: the paper
    sine started near its peak asks up to 14 mm/s over a 1 s window, six times its own peak and
    beyond the speeds the soft loops hold (docs/controller-tuning.md sections 13 and 24)."""
    longest = max(ramp_in_s, duration_s)
    t = shortest = max(ramp_in_s, RAMP_IN_STEP_S)
    steps = 0
    while ramp_in_speed(shape, t) > max_speed_m_s:
        steps += 1
        t = round(shortest + steps * RAMP_IN_STEP_S, 9)  # no drift from adding 0.1 s
        if t > longest:
            raise ProfileError(f"{src}: key profile.ramp_in_max_speed_m_s = {max_speed_m_s:g} m/s "
                               f"is not reached by a ramp-in within the profile's {longest:g} s")
    return t


def paper_sine(duration_s: float = 40.0, phase_rad: float = 0.0, ramp_in_s: float = 1.0) -> Profile:
    """The paper's y = 7.5e-3·sin(0.1π·t) m (with an optional phase and ramp-in)."""
    return Profile(sine(7.5e-3, 20.0, phase_rad), duration_s, ramp_in_s, "paper_sine")
