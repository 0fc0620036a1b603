"""Zenoh commands → validation → clamping → amplifier frames; the command watchdog.

:class:`CommandGate` is the pure decision logic (no I/O, no clock of its own: callers pass the
monotonic time in s), so that every rule of docs/design.md section 6 is tested directly:

* a command is rejected (and counted by reason) when it is malformed, not finite, beyond the
  reject limit, out of sequence, answering a sample that does not exist yet, or stale
  (answering a sample ``stale_periods`` or more periods old), or when the gate is not armed.
  Out of sequence: ``seq`` not above the last accepted one, more than :data:`SEQ_WINDOW`
  above it (rejected without moving the mark, so one hostile ``seq = 2**64 - 1`` cannot lock
  the controller out), or answering an older sample than the last accepted command (a replay);
* an accepted command is clamped in magnitude and slew rate. The slew limit holds per period
  of bench time: the amplifier latches the newest command at each sample boundary, so every
  command sent between two samples stays within ``slew_limit_a_s × period`` of the current in
  force since the latest boundary, however many commands answer that sample. A command that
  answers a sample older than the latest is a deadline miss (:attr:`CommandGate.deadline_misses`);
* the watchdog, real time: trips when ``periods`` bench samples pass without a valid fresh
  command, or *by the clock* ``periods`` periods (or ``wall_timeout_s`` if shorter) after the
  last valid command, also when samples are delayed (the service's timer thread calls
  :meth:`CommandGate.check_clock` at :meth:`CommandGate.clock_deadline_s`);
* the watchdog, lock-step: the bench waits for its controller by design, so the clock only
  catches a stall of ``stall_limit_s`` without progress (no valid command, no new sample), and
  the trip reason names what stalled; a dead controller is caught by its liveliness token
  (:meth:`trip`, called by the service). Tripped, the gate only emits the safe command with
  enable dropped, until :meth:`arm`;
* a valid command with enable dropped *releases* the bench: the safe command goes out and the
  gate disarms (a controller at the end of its run), without counting a watchdog trip;
* the saturation guard, by bench samples in both modes: trips when the current in force was at
  ``±current_limit_a`` for more than ``saturated_s`` of the last ``saturation_window_s``. The
  commands of a saturated limit cycle are finite and within the limits, so nothing else stops
  a loop that bangs the spool between the limits (docs/controller-tuning.md section 20).
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass

from .config import CommandLimits, WatchdogConfig
from .wire.messages import RELEASED, AmplifierCommand, RejectReason

#: how far above the last accepted ``seq`` a command may be (a controller sends one command
#: per sample: this is a second at 1 kHz of commands all rejected, while the watchdog trips
#: after a few periods); the first command after an arm may have any ``seq`` (a new controller)
SEQ_WINDOW = 1024


@dataclass(frozen=True, slots=True)
class Output:
    """What to send to the amplifier: current (A), enable, and the sample it answers."""

    current_a: float
    enable: bool
    sample_seq: int


class CommandGate:
    """Validates commands against the latest sample and keeps the watchdog state;
    ``lockstep``: the clock watchdog only catches a stall (see the module docstring)."""

    def __init__(self, limits: CommandLimits, watchdog: WatchdogConfig, period_s: float,
                 lockstep: bool = False):
        self.limits, self.watchdog, self.period_s = limits, watchdog, period_s
        self.lockstep = lockstep
        self.rejected: Counter[RejectReason] = Counter()
        self.trips = 0
        self.deadline_misses = 0
        self.armed = False
        self.trip_reason = "not armed yet"
        self.latest_sample = -1  # newest sample published
        self._latest_sample_s = 0.0  # when it arrived (s)
        self._last_seq: int | None = None  # seq of the last accepted command since the arm
        self._last_answered = -1  # sample answered by the last accepted command
        self._last_valid_s = 0.0  # when the last valid command arrived (s)
        self._current = limits.safe_current_a  # last current sent (A)
        self._boundary_current = self._current  # current in force since the latest sample (A)
        self._at_limit: deque[bool] = deque(maxlen=max(1, round(watchdog.saturation_window_s
                                                                / period_s)))
        self._n_at_limit = 0  # how many of them are True

    @property
    def last_answered(self) -> int:
        """The sample the last accepted command answered (the latest sample at an arm)."""
        return self._last_answered

    # -- the operator -------------------------------------------------------------------------
    def arm(self, now_s: float) -> None:
        """Explicit (re-)arm: commands are accepted again, fresh from the latest sample on."""
        self.armed, self.trip_reason = True, ""
        self._last_seq = None
        self._last_answered = self.latest_sample
        self._last_valid_s = now_s
        self._at_limit.clear()
        self._n_at_limit = 0

    def disarm(self, reason: str) -> Output:
        """Disarm without a trip (operator, controller release, service stop): the safe output."""
        self.armed, self.trip_reason = False, reason
        self._current = self._boundary_current = self.limits.safe_current_a
        return self.safe_output()

    def trip(self, reason: str) -> Output | None:
        """A watchdog trip for ``reason`` if armed (e.g. the controller's token is gone)."""
        if not self.armed:
            return None
        self.trips += 1
        return self.disarm(reason)

    # -- the bench ----------------------------------------------------------------------------
    def on_sample(self, seq: int, now_s: float) -> Output | None:
        """Note a new sample (a boundary); returns the safe output if it trips the watchdog."""
        self.latest_sample, self._latest_sample_s = seq, now_s
        self._boundary_current = self._current
        if seq - self._last_answered > self.watchdog.periods:
            return self.trip(f"no valid command for {seq - self._last_answered} periods")
        saturated = self._saturation() if self.armed else None
        if saturated is not None:
            return self.trip(saturated)
        return self.check_clock(now_s)

    def _saturation(self) -> str | None:
        """Note whether the current latched at this boundary is at its limit; the trip reason
        when more than ``saturated_s`` of the window was."""
        lim, window = self.limits.current_limit_a, self._at_limit
        if len(window) == window.maxlen:
            self._n_at_limit -= window[0]
        window.append(abs(self._boundary_current) >= lim)
        self._n_at_limit += window[-1]
        if self._n_at_limit <= self.watchdog.saturated_s / self.period_s + 1e-9:
            return None
        at_limit_s, window_s = self._n_at_limit * self.period_s, len(window) * self.period_s
        return (f"the current was at its ±{lim:g} A limit for {at_limit_s:.3f} s of the last "
                f"{window_s:.3f} s: saturated (a limit cycle, or a load the spool cannot move)")

    def check_clock(self, now_s: float) -> Output | None:
        """The clock watchdog; returns the safe output when it trips."""
        reason = self._clock_fault(now_s) if self.armed else None
        return None if reason is None else self.trip(reason)

    def clock_deadline_s(self) -> float | None:
        """When :meth:`check_clock` trips at the latest if nothing happens (s); None disarmed."""
        if not self.armed:
            return None
        if self.lockstep:
            return max(self._last_valid_s, self._latest_sample_s) + self.watchdog.stall_limit_s
        return self._last_valid_s + min(self.watchdog.periods * self.period_s,
                                        self.watchdog.wall_timeout_s)

    def _clock_fault(self, now_s: float) -> str | None:
        deadline = self.clock_deadline_s()
        if deadline is None or now_s <= deadline:
            return None
        if self.lockstep:
            since = now_s - max(self._last_valid_s, self._latest_sample_s)
            if self._last_answered >= self.latest_sample:
                return f"the bench stalled: no sample after sample {self.latest_sample} " \
                       f"for {since:.3f} s"
            return f"the controller stalled: no valid command for sample " \
                   f"{self.latest_sample} for {since:.3f} s"
        since = now_s - self._last_valid_s
        return f"no valid command for {since:.3f} s ({since / self.period_s:.1f} periods) " \
               f"by the clock"

    def safe_output(self) -> Output:
        return Output(self.limits.safe_current_a, False, max(self.latest_sample, 0))

    # -- the controller -----------------------------------------------------------------------
    def on_command(self, cmd: AmplifierCommand, now_s: float) -> Output | RejectReason:
        """The output for a valid command, or the reason it is rejected (also counted)."""
        reason = self._check(cmd)
        if reason is not None:
            self.rejected[reason] += 1
            return reason
        if cmd.sample_seq < self.latest_sample:
            self.deadline_misses += 1
        self._last_seq, self._last_answered, self._last_valid_s = cmd.seq, cmd.sample_seq, now_s
        if not cmd.enable:
            return self.disarm(RELEASED)
        self._current = self._clamp(cmd.current_a)
        return Output(self._current, True, cmd.sample_seq)

    def _check(self, cmd: AmplifierCommand) -> RejectReason | None:
        if not math.isfinite(cmd.current_a):
            return RejectReason.NON_FINITE
        if abs(cmd.current_a) > self.limits.current_reject_a:
            return RejectReason.OUT_OF_RANGE
        if not self._in_sequence(cmd):
            return RejectReason.OUT_OF_SEQUENCE
        if cmd.sample_seq > self.latest_sample:
            return RejectReason.FUTURE_SAMPLE
        if self.latest_sample - cmd.sample_seq >= self.limits.stale_periods:
            return RejectReason.STALE
        if not self.armed:
            return RejectReason.DISARMED
        return None

    def _in_sequence(self, cmd: AmplifierCommand) -> bool:
        if cmd.sample_seq < self._last_answered:
            return False
        return self._last_seq is None or self._last_seq < cmd.seq <= self._last_seq + SEQ_WINDOW

    def _clamp(self, target_a: float) -> float:
        """``target_a`` within the current limit and one period's slew of the boundary current."""
        lim = self.limits.current_limit_a
        step = self.limits.slew_limit_a_s * self.period_s
        target = min(max(target_a, -lim), lim)
        base = self._boundary_current
        return min(max(target, base - step), base + step)
