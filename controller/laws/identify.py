"""The friction identification's law: the PID of eq. (1) with its own gains, letting go of the
spool at rest so that the presliding steps are made in open loop.

While the reference moves it is the PID (``controller.laws.pid``). Once the reference has been
at rest for ``hold_after_s`` the command is frozen at its recent mean (τ = 0.1 s): closed loop
at rest, the LVDT noise the PID feeds back makes the spool reverse in presliding and the
bristle creep to z = 0, so the rest force would not be the friction. A reference step of up to
``open_band_m`` from there is an open-loop force step u = u_hold + k_step·(x_d − x_hold);
further away, or if the spool breaks away (|x̂ − x_d| > ``open_band_m``), the PID takes over
again, bumplessly (integral set to give the same u).

In closed loop the PID's output u passes a lead against the amplifier's lag,
u + (``lead_s``/T)·(u − u_prev) (the backward difference of 1 + lead_s·s). It fades in with
the reference speed as the PID's derivative does (``d_speed_m_s``): the sliding equilibrium
between about 3 and 15 mm/s is open-loop unstable (docs/identification.md) and every fraction
of a millisecond of loop delay counts there, while at rest and at the slowest speeds the lead
would only amplify the LVDT noise.

With ``friction`` set (the two-pass sweep's second pass, docs/identification.md) the closed-loop
command also carries the LuGre feed-forward of those parameters driven by the reference ahead,
as the feed-forward law's (:func:`valvebench.controller.laws.feedforward.lugre_ff`). It is an
input from the reference, not a feedback: the friction the fit measures comes from the
pressures (eq. 30), never from this command.
"""

from __future__ import annotations

from typing import NamedTuple

from valvebench.controller.laws import pid
from valvebench.controller.laws.common import Meas
from valvebench.controller.laws.feedforward import lugre_ff
from valvebench.controller.laws.friction import Friction

AVERAGE_S = 0.1  # time constant of the mean command that is frozen (s)


class IdentifyParams(NamedTuple):
    pid: pid.PIDParams
    hold_after_s: float  # rest time before the command is frozen (s)
    k_step_n_m: float  # open-loop force per metre of reference step (N/m)
    open_band_m: float  # steps beyond this from the frozen reference close the loop (m)
    lead_s: float = 0.0  # closed loop: lead against the amplifier lag (s); 0: none
    friction: Friction | None = None  # set: closed loop adds its LuGre feed-forward (pass 2)


class IdentifyState(NamedTuple):
    pid: pid.PIDState = pid.PIDState()
    rest_s: float = 0.0  # how long the reference has been at rest (s)
    u_mean: float = 0.0  # running mean of the command (N)
    x_hold: float | None = None  # reference where the command was frozen (m); None: closed
    u: float = 0.0  # last command (N)
    u_pid: float = 0.0  # last PID output before the lead (N)
    z: float = 0.0  # bristle state of the feed-forward's model (m)
    f_ff: float = 0.0  # last friction feed-forward in u (N)


def step(t_s: float, period_s: float, m: Meas, s: IdentifyState,
         p: IdentifyParams) -> tuple[float, IdentifyState]:
    """One step: (force demand u (N), new state)."""
    rest = s.rest_s + period_s if m.v_d == 0.0 else 0.0
    if (s.x_hold is not None and abs(m.x_d - s.x_hold) <= p.open_band_m
            and abs(m.x_hat - m.x_d) <= p.open_band_m):
        u = s.u_mean + p.k_step_n_m * (m.x_d - s.x_hold)
        return u, s._replace(rest_s=rest, u=u)
    ps, u_prev = s.pid, s.u_pid
    if s.x_hold is not None:  # closing the loop; the rest starts again
        ps, rest, u_prev = _bumpless(m, s.u - s.f_ff, p.pid), 0.0, s.u - s.f_ff
    u_pid, ps = pid.step(t_s, period_s, m, ps, p.pid)
    u = u_pid + p.lead_s * pid.speed_fade(m.v_d, p.pid) / period_s * (u_pid - u_prev)
    z, f_ff = s.z, 0.0
    if p.friction is not None:
        f_ff, z = lugre_ff(s.z, m.v_ahead, p.friction, 0.0, period_s)
    u_mean = s.u_mean + min(1.0, period_s / AVERAGE_S) * (u_pid + f_ff - s.u_mean)
    x_hold = m.x_d if rest >= p.hold_after_s else None
    return u + f_ff, IdentifyState(ps, rest, u_mean, x_hold, u + f_ff, u_pid, z, f_ff)


def _bumpless(m: Meas, u: float, p: pid.PIDParams) -> pid.PIDState:
    """A PID state whose next output is about ``u`` (N)."""
    e = m.x_d - m.x_hat
    return pid.PIDState(p.T_i * (u / p.k_p - e), u)
