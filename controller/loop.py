"""One controller answering bench samples: estimator → reference → law → actuator map.

The same object runs in the zenoh service and in the offline mode, so the numbers of the two
cannot differ. Time is the bench's (``BenchSample.stamp_ns``) counted from the first sample
whose status shows the amplifier enabled; the Kalman filter predicts over the actual interval
between bench stamps. Until then (the daq is not armed yet) the loop answers with a zero
command and does not run its profile; if enable drops during the run (watchdog trip, operator
disarm) the run is interrupted and starts again from t = 0 once the bench is enabled again.
A run that starts with the spool away from the profile's start blends into it
(:func:`~valvebench.controller.profiles.bumpless_start`), not with a step.
A command that comes out non-finite (an estimate or a law state gone NaN) is never sent: the
loop releases the bench instead and says why in :attr:`ControlLoop.failure`.
"""

from __future__ import annotations

import math
import time
from typing import Any, NamedTuple

from valvebench.daq.wire import (AmplifierCommand, BenchSample, BenchStatus, ControlLaw,
                                 ControllerState)

from valvebench.controller import estimator as kf
from valvebench.controller.laws import Law
from valvebench.controller.laws.common import Meas
from valvebench.controller.actuator import Actuator
from valvebench.controller.spool_ekf import SpoolEKF
from valvebench.controller.profiles import Profile, StartBlend, bumpless_start

LAW_IDS = {"pid": ControlLaw.PID, "feedforward": ControlLaw.FEEDFORWARD,
           "adaptive": ControlLaw.ADAPTIVE, "identify": ControlLaw.IDENTIFY}
_NAN = math.nan


class LoopConfig(NamedTuple):
    law: Law
    profile: Profile
    actuator: Actuator
    estimator: kf.EstimatorParams
    period_s: float  # nominal control period (s)
    lead_s: float  # reference look-ahead for the feed-forward terms (s)


def _filter(est: kf.EstimatorParams, actuator: Actuator) -> kf.VelocityKF | SpoolEKF:
    """The velocity estimator the parameters describe: constant-velocity, or the spool's EKF
    (on the main-stage map's force; ``controller.setup`` picks the former for the PID and for
    the two-stage map)."""
    if est.spool is None:
        return kf.VelocityKF(est.q, est.r_m2)
    return SpoolEKF(est.spool, est.q, est.r_m2, actuator.params,
                    command_delay_s=est.command_delay_s)


class ControlLoop:
    """Answers each sample with an :class:`AmplifierCommand` and a :class:`ControllerState`."""

    def __init__(self, cfg: LoopConfig):
        self.cfg = cfg
        self._seq = 0
        self.last_sample = -1
        self.missing = 0  # samples never seen (gaps in seq)
        self.repeated = 0  # samples seen twice or out of order (not answered)
        self.interruptions = 0  # runs cut short by enable dropping
        self._released = False
        self.failure: str | None = None  # why the loop released the bench early, if it did
        self._restart()

    def _restart(self) -> None:
        self._law_state: Any = self.cfg.law.initial
        self._map_state: Any = self.cfg.actuator.initial
        self._filter = _filter(self.cfg.estimator, self.cfg.actuator)
        self._t0_ns: int | None = None
        self._start: StartBlend | None = None  # the run's bumpless start, if it needs one

    def t_s(self, sample: BenchSample) -> float:
        """Run time of ``sample`` (s): bench time since the first answered sample."""
        return 0.0 if self._t0_ns is None else (sample.stamp_ns - self._t0_ns) * 1e-9

    @property
    def finished(self) -> bool:
        """Whether the profile is over and the bench has been released."""
        return self._released

    def answer(self, sample: BenchSample) -> tuple[AmplifierCommand, ControllerState | None] | None:
        """The command and state for ``sample`` (no state while waiting to be enabled); None
        for a repeated or older sample."""
        if sample.seq <= self.last_sample:
            self.repeated += 1
            return None
        if self.last_sample >= 0:
            self.missing += sample.seq - self.last_sample - 1
        self.last_sample = sample.seq
        if not sample.status & BenchStatus.ENABLED:
            if self._t0_ns is not None:
                self.interruptions += 1
                self._restart()
            self._seq += 1
            return AmplifierCommand(self._seq, sample.seq, time.time_ns(), 0.0, True), None
        started = time.perf_counter()
        c = self.cfg
        if self._t0_ns is None:
            self._t0_ns = sample.stamp_ns
            self._start = bumpless_start(c.profile, sample.position_m)
        t = self.t_s(sample)
        if t >= c.profile.duration_s or self._released:  # the end: release the bench
            self._released = True
            self._seq += 1
            return AmplifierCommand(self._seq, sample.seq, time.time_ns(), 0.0, False), None
        x = sample.position_m
        k = self._filter.step(t, x)
        xd, vd, ad = self._reference(t)
        meas = Meas(x, k.x, k.v, xd, vd, ad, *self._reference(t + c.lead_s))
        u, self._law_state = c.law.step(t, c.period_s, meas, self._law_state, c.law.params)
        current, self._map_state = c.actuator.step(u, sample.p_l_pa, c.period_s,
                                                   self._map_state, c.actuator.params)
        if not math.isfinite(current):
            return self._fail(sample, t, f"x̂ {k.x:.6g} m, v̂ {k.v:.6g} m/s, force {u:.6g} N")
        self._filter.commanded(current)
        self._seq += 1
        command = AmplifierCommand(self._seq, sample.seq, time.time_ns(), current, True)
        return command, self._state(sample, k, meas, u, current, time.perf_counter() - started)

    def _reference(self, t_s: float) -> tuple[float, float, float]:
        """(x_d, v_d, a_d) at run time t (s): the profile's, with the bumpless start if any."""
        x, v, a = self.cfg.profile.sample(t_s)
        if self._start is None:
            return x, v, a
        dx, dv, da = self._start.sample(t_s)
        return x + dx, v + dv, a + da

    def _fail(self, sample: BenchSample, t_s: float, what: str) -> tuple[AmplifierCommand, None]:
        """Release the bench (0 A, amplifier disabled) instead of a non-finite command."""
        self.failure = (f"{self.cfg.law.name}: non-finite command for sample {sample.seq} "
                        f"(t = {t_s:.4f} s; {what}); the bench was released")
        self._released = True
        self._seq += 1
        return AmplifierCommand(self._seq, sample.seq, time.time_ns(), 0.0, False), None

    def _state(self, sample: BenchSample, k: kf.KFState, m: Meas, u: float, current: float,
               cost_s: float) -> ControllerState:
        s = self._law_state
        get = lambda name: float(getattr(s, name, _NAN))  # noqa: E731
        return ControllerState(
            sample.seq, sample.stamp_ns, sample.stamp, m.x_d, m.v_d, k.x, k.v, k.p22,
            m.x_m - m.x_d, get("eps"), get("z0"), get("z1"), get("s0"), get("s1"), get("s"),
            get("f_hat"), u, current, cost_s * 1e6, int(LAW_IDS[self.cfg.law.name]))
