"""Zenoh commands → validation → clamping → amplifier frames; the command watchdog.

:class:`CommandGate` is the pure decision logic (no I/O, no clock of its own: callers pass the
wall time), so that every rule of DESIGN section 6 is tested directly:

* a command is rejected (and counted by reason) when it is malformed, not finite, beyond the
  reject limit, out of sequence (``seq`` not increasing, or answering an older sample than the
  last accepted one: a replay), answering a sample that does not exist yet, or stale (answering
  a sample ``stale_periods`` or more periods old), or when the gate is not armed;
* an accepted command is clamped in magnitude and slew rate; one that answers a sample older
  than the latest (it came after the next sample: the amplifier held the previous command for
  a period) is a deadline miss, counted in :attr:`CommandGate.deadline_misses`;
* the watchdog trips when ``periods`` bench samples pass without a valid fresh command, or when
  no valid command came for ``wall_timeout_s`` of wall time (a stalled bench or lock-step run).
  Tripped, the gate only emits the safe command with enable dropped, until :meth:`arm`.
* a valid command with enable dropped *releases* the bench: the safe command goes out and the
  gate disarms (a controller at the end of its run), without counting a watchdog trip.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

from .config import CommandLimits, WatchdogConfig
from .wire.messages import AmplifierCommand, RejectReason


@dataclass(frozen=True, slots=True)
class Output:
    """What to send to the amplifier: current (A), enable, and the sample it answers."""

    current_a: float
    enable: bool
    sample_seq: int


class CommandGate:
    """Validates commands against the latest sample and keeps the watchdog state."""

    def __init__(self, limits: CommandLimits, watchdog: WatchdogConfig, period_s: float):
        self.limits, self.watchdog, self.period_s = limits, watchdog, period_s
        self.rejected: Counter[RejectReason] = Counter()
        self.trips = 0
        self.deadline_misses = 0
        self.armed = False
        self.trip_reason = "not armed yet"
        self.latest_sample = -1  # newest sample published
        self._last_seq = -1  # seq of the last accepted command
        self._last_answered = -1  # sample answered by the last accepted command
        self._last_valid_wall = 0.0
        self._current = limits.safe_current_a  # last current sent (A)

    # -- the operator -------------------------------------------------------------------------
    def arm(self, now_s: float) -> None:
        """Explicit (re-)arm: commands are accepted again, fresh from the latest sample on."""
        self.armed, self.trip_reason = True, ""
        self._last_seq = -1
        self._last_answered = self.latest_sample
        self._last_valid_wall = now_s

    # -- the bench ----------------------------------------------------------------------------
    def on_sample(self, seq: int, now_s: float) -> Output | None:
        """Note a new sample; returns the safe output if this sample trips the watchdog."""
        self.latest_sample = seq
        if self.armed and seq - self._last_answered > self.watchdog.periods:
            return self._trip(f"no valid command for {seq - self._last_answered} periods")
        return self.check_wall(now_s)

    def check_wall(self, now_s: float) -> Output | None:
        """The wall-clock watchdog; returns the safe output when it trips."""
        if self.armed and now_s - self._last_valid_wall > self.watchdog.wall_timeout_s:
            return self._trip(f"no valid command for {now_s - self._last_valid_wall:.3f} s")
        return None

    def safe_output(self) -> Output:
        return Output(self.limits.safe_current_a, False, max(self.latest_sample, 0))

    def _trip(self, reason: str) -> Output:
        self.armed, self.trip_reason = False, reason
        self.trips += 1
        self._current = self.limits.safe_current_a
        return self.safe_output()

    # -- the controller -----------------------------------------------------------------------
    def on_command(self, cmd: AmplifierCommand, now_s: float) -> Output | RejectReason:
        """The output for a valid command, or the reason it is rejected (also counted)."""
        reason = self._check(cmd)
        if reason is not None:
            self.rejected[reason] += 1
            return reason
        if cmd.sample_seq < self.latest_sample:
            self.deadline_misses += 1
        periods = max(cmd.sample_seq - self._last_answered, 1)
        self._last_seq, self._last_answered, self._last_valid_wall = cmd.seq, cmd.sample_seq, now_s
        if not cmd.enable:
            self.armed, self.trip_reason = False, "released by the controller"
            self._current = self.limits.safe_current_a
            return Output(self._current, False, cmd.sample_seq)
        self._current = self._clamp(cmd.current_a, periods * self.period_s)
        return Output(self._current, True, cmd.sample_seq)

    def _check(self, cmd: AmplifierCommand) -> RejectReason | None:
        if not math.isfinite(cmd.current_a):
            return RejectReason.NON_FINITE
        if abs(cmd.current_a) > self.limits.current_reject_a:
            return RejectReason.OUT_OF_RANGE
        if cmd.seq <= self._last_seq or cmd.sample_seq < self._last_answered:
            return RejectReason.OUT_OF_SEQUENCE
        if cmd.sample_seq > self.latest_sample:
            return RejectReason.FUTURE_SAMPLE
        if self.latest_sample - cmd.sample_seq >= self.limits.stale_periods:
            return RejectReason.STALE
        if not self.armed:
            return RejectReason.DISARMED
        return None

    def _clamp(self, target_a: float, dt_s: float) -> float:
        lim = self.limits.current_limit_a
        step = self.limits.slew_limit_a_s * dt_s
        target = min(max(target_a, -lim), lim)
        return min(max(target, self._current - step), self._current + step)
