"""The centre crossing as a designed event: the law's reference rests at x = 0 while the preload flips.

Where the spool passes x = 0 the centring spring's preload flips by 2·F_mk0 (100 N) at once.
No command with a 1 ms period and a 0.5 ms actuator lag can flip with it: a spool that keeps
sliding gets the flip microseconds early or late, and either is launched or is stopped by the
spring and then breaks away across the Stribeck slope (the ~250 µm slip of
docs/controller-tuning.md section 13). The spring itself gives a better moment: a spool at
x = 0 is held by it for any net force within ±F_mk0, so a flip of the command there moves
nothing.

The governor makes that the plan. The law tracks a *governed* reference x_g(t) = x_d(t − Δ(t)):

0. over ``advance_over_s`` before the rest, Δ goes smoothly to −``advance_s``: the reference
   arrives early, so that the rest and the restart's lag (steps 2–3, ~9 ms) fall about
   half before the profile's crossing and half after it, not all after (section 23);
1. the reference comes to rest ``past_m`` beyond the centre (the spring stops the spool at
   x = 0, and the position feedback keeps it pressed there);
2. ``flip_s`` into the rest, once the spool estimate has been at the centre for ``settle_s``,
   the law's preload term flips (the spool is held by the spring); until then the law's
   friction model takes the bristle the spool arrived with (:func:`rest_bristle`), a spool
   short of the centre is pushed onto it (:func:`press`), and at the flip the rest moves to
   the centre itself;
3. ``dwell_s`` after the flip the reference's speed ramps back from 0 over ``restart_s``: the spool
   leaves the centre with the friction its model expects, its bristles relaxing as in sliding;
4. the lag Δ it has built up then decays with time constant ``catch_up_s``, at a speed within
   Δ/catch_up_s of the reference's (a slow catch-up keeps the spool out of the steeper Stribeck
   slope that a soft loop cannot hold; section 14). A reference that turns back before the
   centre hands its advance to the same decay.

Errors, metrics and everything published are against the test profile's x_d: the lag is paid
for in max |e|, as it should be. Between crossings Δ = 0 and x_g = x_d.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from valvebench.controller.laws.common import Meas, observer_step, sign, smoothstep
from valvebench.controller.laws.friction import Friction, g


PLAN_PERIODS = 4  # a crossing is planned this many periods past the lead before the rest


class CrossingParams(NamedTuple):
    """The crossing plan (s, m, m/s)."""

    past_m: float = 2e-6  # the rest is this far past the centre until the flip, then at it (m)
    flip_s: float = 2e-3  # the preload term flips no sooner than this after the rest began (s)
    arrive_m: float = 1e-6  # … and once the spool estimate is within this of the centre (m)
    settle_s: float = 0.0  # … has been for this long (s)
    wait_s: float = 20e-3  # … or this long after the rest began, arrived or not (s)
    press_n_s: float = 0.0  # from flip_s into the rest until the flip, a push growing at this rate (N/s)
    dwell_s: float = 2e-3  # the reference rests this long after the flip (s)
    restart_s: float = 10e-3  # its speed ramps from 0 back to the profile's over this (s)
    catch_up_s: float = 0.1  # time constant of the lag's decay afterwards (s)
    advance_s: float = 0.0  # the reference arrives at its rest this much early … (s)
    advance_over_s: float = 0.1  # … gained over this long before the rest (s)
    min_speed_m_s: float = 0.2e-3  # crossings slower than this are not governed (m/s)


class CrossingState(NamedTuple):
    """The plan in force: no crossing planned while ``t_stop`` is NaN."""

    lag_s: float = 0.0  # Δ at ``t_s`` while no crossing is planned (s)
    t_s: float = 0.0  # when ``lag_s`` held (s)
    t_stop: float = math.nan  # when the reference comes to rest (s)
    lag_stop: float = 0.0  # Δ at t_stop (s)
    direction: float = 0.0  # sign of the crossing's velocity
    t_flip: float = math.inf  # when the flip acts, once decided (s)
    z_m: float = 0.0  # bristle state driven by the spool's estimated velocity v̂ (m)
    t_arrived: float = math.inf  # since when the spool estimate has been at the centre (s)
    t_advance: float = math.nan  # when the reference began to gain ``advance_s`` (s)


def at_period(p: CrossingParams | None, scale: float) -> CrossingParams | None:
    """The plan (None: no plan) for a loop period ``scale`` times the one it was tuned at: the
    times that count commands in flight and estimates (``flip_s``, ``settle_s``, ``dwell_s``)
    scale with the period; those of the spool (``wait_s``, ``restart_s``, ``catch_up_s``, the
    advance) do not
    (docs/controller-tuning.md section 18: at 2 kHz, halved, 11.1-12.7 µm instead of 14.6-16.4)."""
    if p is None:
        return None
    return p._replace(flip_s=p.flip_s * scale, settle_s=p.settle_s * scale,
                      dwell_s=p.dwell_s * scale)


def at_command_delay(p: CrossingParams | None, shift_s: float) -> CrossingParams | None:
    """The plan (None: no plan) for a command that acts ``shift_s`` (s) later than the delay it
    was tuned at (negative: sooner): the rests that wait for a command in flight (``flip_s``,
    ``dwell_s``) move by it; ``settle_s`` counts estimates and stays (docs/controller-tuning.md
    section 22)."""
    if p is None:
        return None
    return p._replace(flip_s=p.flip_s + shift_s, dwell_s=p.dwell_s + shift_s)


def _smoothstep_integral(s: float) -> float:
    """∫₀ˢ of the quintic smoothstep 10u³ − 15u⁴ + 6u⁵ (:func:`~.common.smoothstep`)."""
    return s**4 * (2.5 - 3.0 * s + s * s)


def _catching_up(d0: float, dt: float, p: CrossingParams) -> tuple[float, float, float]:
    """(Δ, r, dr/dt) ``dt`` after a lag ``d0`` began to decay with time constant catch_up_s."""
    d = d0 * math.exp(-dt / p.catch_up_s)
    return d, 1.0 + d / p.catch_up_s, -d / p.catch_up_s**2


def _advancing(t: float, st: CrossingState, p: CrossingParams) -> tuple[float, float, float]:
    """(Δ, r, dr/dt) at t while the reference gains ``advance_s`` before a crossing: the
    catch-up's Δ_c blended into −advance_s by a quintic S over ``advance_over_s``."""
    d_c, r_c, dr_c = _catching_up(st.lag_s, t - st.t_s, p)
    s, ds, dds = smoothstep((t - st.t_advance) / p.advance_over_s)
    h = p.advance_over_s
    gap = d_c + p.advance_s  # Δ = Δ_c − S·gap
    d_dot_c = 1.0 - r_c
    d = d_c - s * gap
    d_dot = d_dot_c - (ds / h) * gap - s * d_dot_c
    d_ddot = -dr_c - (dds / h**2) * gap - 2.0 * (ds / h) * d_dot_c + s * dr_c
    return d, 1.0 - d_dot, -d_ddot


def lag(t: float, st: CrossingState, p: CrossingParams) -> tuple[float, float, float]:
    """(Δ (s), rate r = dτ/dt, dr/dt (1/s)) of the governed time τ = t − Δ at time t."""
    if math.isnan(st.t_stop) or t < st.t_stop:
        if not math.isnan(st.t_advance):
            return _advancing(t, st, p)
        return _catching_up(st.lag_s, t - st.t_s, p)
    t_restart = st.t_flip + p.dwell_s
    if t < t_restart:
        return st.lag_stop + (t - st.t_stop), 0.0, 0.0
    rested = t_restart - st.t_stop
    s = (t - t_restart) / p.restart_s
    if s < 1.0:
        r, dr_ds, _ = smoothstep(s)
        d = st.lag_stop + rested + p.restart_s * (s - _smoothstep_integral(s))
        return d, r, dr_ds / p.restart_s
    return _catching_up(st.lag_stop + rested + 0.5 * p.restart_s,
                        t - t_restart - p.restart_s, p)


def resting(t: float, st: CrossingState, p: CrossingParams) -> bool:
    """Whether the governed reference rests at the centre at time t."""
    return not math.isnan(st.t_stop) and st.t_stop <= t < st.t_flip + p.dwell_s


def governed(t: float, x: float, v: float, a: float, st: CrossingState,
             p: CrossingParams) -> tuple[float, float, float]:
    """(x_g, v_g, a_g) at t from the profile's (x_d, v_d, a_d) at t, Δ expanded to second order."""
    if resting(t, st, p):  # pressed on the spring's centre until the flip, then at it
        return (st.direction * p.past_m if t < st.t_flip else 0.0), 0.0, 0.0
    d, r, dr = lag(t, st, p)
    v_tau = v - a * d
    return x - v * d + 0.5 * a * d * d, r * v_tau, r * r * a + dr * v_tau


def plan(t: float, period_s: float, lead_s: float, m: Meas, st: CrossingState,
         p: CrossingParams) -> CrossingState:
    """The state for this step: a finished crossing handed to the catch-up; the flip decided
    once the spool is at the centre; the advance begun early enough to be gained before the
    rest is planned (a quarter of ``advance_over_s`` to spare), and undone if the reference
    turns away; a new crossing planned once the governed reference will
    reach its rest within ``PLAN_PERIODS`` periods past the lead (before any rule of the
    law's own could see the crossing in a command's period)."""
    if not math.isnan(st.t_stop):
        if math.isinf(st.t_flip):
            return _flip(t, period_s, m, st, p)
        if t < st.t_flip + p.dwell_s + p.restart_s:
            return st
        d, _, _ = lag(t, st, p)
        st = CrossingState(lag_s=d, t_s=t, z_m=st.z_m)
    x, v, _ = governed(t, m.x_d, m.v_d, m.a_d, st, p)
    if abs(v) < p.min_speed_m_s:
        return st
    direction = sign(v)
    to_go = (direction * p.past_m - x) / v  # time until the rest position (s)
    horizon = lead_s + PLAN_PERIODS * period_s
    if x * direction >= 0.0 or to_go < 0.0:  # moving away from the centre: an advance undone
        return st if math.isnan(st.t_advance) else CrossingState(lag(t, st, p)[0], t, z_m=st.z_m)
    if (p.advance_s > 0.0 and math.isnan(st.t_advance)
            and to_go <= horizon + p.advance_s + 1.25 * p.advance_over_s):  # a quarter to spare
        return st._replace(t_advance=t)
    if to_go > horizon:
        return st
    t_stop = t + to_go
    d_stop, _, _ = lag(t_stop, st, p)
    return st._replace(t_stop=t_stop, lag_stop=d_stop, direction=direction)


def _flip(t: float, period_s: float, m: Meas, st: CrossingState,
          p: CrossingParams) -> CrossingState:
    """The plan with the flip's time decided by this step's command (acting over
    [t + T, t + 2T]) if it is due: ``flip_s`` into the rest and the spool estimate at the
    centre for ``settle_s``, or ``wait_s`` into it; a period later if the spool was pressed
    (the push decays through the actuator lag before the preload steps)."""
    earliest = st.t_stop + p.flip_s
    at_centre = st.direction * m.x_hat >= -p.arrive_m
    st = st._replace(t_arrived=(min(st.t_arrived, t) if at_centre else math.inf))
    if t + 2.0 * period_s <= earliest:
        return st
    arrived = t - st.t_arrived >= p.settle_s - 1e-9 * period_s
    if not arrived and t + 2.0 * period_s < st.t_stop + p.wait_s:
        return st
    pressed = p.press_n_s > 0.0 and t + period_s > earliest  # the last command pushed
    return st._replace(t_flip=max(earliest, t + (2.0 if pressed else 1.0) * period_s))


def govern(t: float, period_s: float, lead_s: float, m: Meas, st: CrossingState,
           p: CrossingParams, fr: Friction) -> tuple[Meas, CrossingState]:
    """(the law's input with the governed reference, new state); x_m and the estimates kept.

    The state also carries a bristle z_m driven by v̂ through the law's friction shape ``fr``
    (:func:`rest_bristle`).
    """
    z_m = observer_step(st.z_m, m.v_hat, abs(m.v_hat) / g(fr, m.v_hat), period_s)
    st = plan(t, period_s, lead_s, m, st._replace(z_m=z_m), p)
    now = governed(t, m.x_d, m.v_d, m.a_d, st, p)
    ahead = governed(t + lead_s, m.x_ahead, m.v_ahead, m.a_ahead, st, p)
    return m._replace(x_d=now[0], v_d=now[1], a_d=now[2], x_ahead=ahead[0], v_ahead=ahead[1],
                      a_ahead=ahead[2]), st


def rest_bristle(t: float, st: CrossingState, p: CrossingParams) -> float | None:
    """The bristle state the law's friction model takes at rest, from the reference's stop to
    the flip: z_m, or None (the law's own observer).

    The law's observers are driven by the reference's speed, so at rest they hold the
    bristle of sliding at v_d. The spool's rest friction is that of its own speed on arrival,
    which the sliding ripple puts ±1 mm/s off v_d: over the Stribeck slope (~2000 N·s/m at
    2.4 mm/s) ±2 N, more than the ~1 N between the rest friction and break-away. A flip
    on the wrong friction then launches the spool (drift bench, seed 2: a 340 µm slip).
    """
    if not resting(t, st, p) or t >= st.t_flip:
        return None
    return st.z_m


def press(t: float, period_s: float, st: CrossingState, p: CrossingParams) -> float:
    """The push (N) toward the centre over the command's period [t + T, t + 2T]: from ``flip_s``
    into the rest until the flip, growing at ``press_n_s``; 0 otherwise.

    A spool that stops short of the centre is held by its static friction, which exceeds the
    friction of sliding that the law's model holds by the Stribeck drop (~3 N at 2.4 mm/s);
    a position gain of 7e4 N/m gives 0.35 N for 5 µm. Pressed, it breaks away and the spring
    stops it at x = 0; flipped where it stands, the preload's 100 N step launches it.
    """
    if not resting(t, st, p) or not math.isinf(st.t_flip):
        return 0.0
    return st.direction * p.press_n_s * max(0.0, t + 2.0 * period_s - st.t_stop - p.flip_s)


def preload_and_press(t: float, period_s: float, st: CrossingState, p: CrossingParams | None,
                      own: tuple[float, float]) -> tuple[float, float, float]:
    """(preload factor, held sign, push (N)) over the command's period: :func:`preload` and
    :func:`press` of the plan ``p``, or ``own`` and no push without one."""
    if p is None:
        return own[0], own[1], 0.0
    return (*preload(t, period_s, st, p, own), press(t, period_s, st, p))


def preload(t: float, period_s: float, st: CrossingState, p: CrossingParams,
            own: tuple[float, float]) -> tuple[float, float]:
    """(preload factor in [−1, 1] over the command's period [t + T, t + 2T], held sign).

    While a crossing is planned: the old side until the flip, then the new one, the period
    with the flip getting the average; otherwise ``own``, the law's own rule.
    """
    if math.isnan(st.t_stop):
        return own
    f = min(max((t + 2.0 * period_s - st.t_flip) / period_s, 0.0), 1.0)
    return st.direction * (2.0 * f - 1.0), (st.direction if f == 1.0 else -st.direction)
