"""CommandGate: validation, clamping and the watchdog as pure logic."""

from __future__ import annotations

import math

import pytest

from valvebench.daq.actuation import SEQ_WINDOW, CommandGate, Output
from valvebench.daq.config import CommandLimits, WatchdogConfig
from valvebench.daq.wire import AmplifierCommand
from valvebench.daq.wire.messages import RejectReason


def gate(periods=3, wall=1.0, **limits) -> CommandGate:
    g = CommandGate(CommandLimits(**limits), WatchdogConfig(periods=periods,
                                                            wall_timeout_s=wall), 1e-3)
    g.on_sample(0, 0.0)
    g.arm(0.0)
    return g


def cmd(seq, sample, current=0.1, enable=True):
    return AmplifierCommand(seq, sample, 0, current, enable)


def test_a_new_gate_is_disarmed():
    g = CommandGate(CommandLimits(), WatchdogConfig(), 1e-3)
    g.on_sample(0, 0.0)
    assert g.on_command(cmd(1, 0), 0.0) is RejectReason.DISARMED


@pytest.mark.parametrize("current,reason", [(math.nan, RejectReason.NON_FINITE),
                                            (math.inf, RejectReason.NON_FINITE),
                                            (3.21, RejectReason.OUT_OF_RANGE)])
def test_bad_values_are_rejected_and_counted(current, reason):
    g = gate()
    assert g.on_command(cmd(1, 0, current), 0.0) is reason
    assert g.rejected[reason] == 1


def test_stale_means_stale_periods_or_more_old():
    g = gate(periods=100)
    for k in range(1, 4):
        g.on_sample(k, 0.0)
    assert isinstance(g.on_command(cmd(1, 2), 0.0), Output)  # one period late: tolerated
    assert g.on_command(cmd(2, 1), 0.0) is RejectReason.OUT_OF_SEQUENCE  # older than accepted
    g.on_sample(4, 0.0)
    assert g.on_command(cmd(3, 2), 0.0) is RejectReason.STALE


def test_the_slew_limit_holds_per_bench_period_however_many_commands_answer_a_sample():
    """Issue 19: 20 commands answering one sample used to get 20 periods' worth of slew."""
    g = gate(periods=100, slew_limit_a_s=100.0)  # 0.1 A per period
    outs = [g.on_command(cmd(n, 0, 2.0), 0.0).current_a for n in range(1, 21)]
    assert outs == pytest.approx([0.1] * 20)
    g.on_sample(1, 0.0)  # the boundary: 0.1 A in force from here
    assert g.on_command(cmd(21, 1, -2.0), 0.0).current_a == pytest.approx(0.0)
    assert g.on_command(cmd(22, 1, 2.0), 0.0).current_a == pytest.approx(0.2)


def test_a_held_current_moves_one_period_of_slew_after_samples_without_command():
    """The amplifier held 0.1 A over the unanswered samples: the next step is one period's."""
    g = gate(periods=100, slew_limit_a_s=100.0)
    assert g.on_command(cmd(1, 0, 1.0), 0.0).current_a == pytest.approx(0.1)
    for k in range(1, 4):
        g.on_sample(k, 0.0)
    assert g.on_command(cmd(2, 3, 1.0), 0.0).current_a == pytest.approx(0.2)


def test_after_a_trip_the_current_ramps_from_the_safe_current():
    g = gate(periods=1, slew_limit_a_s=100.0)
    for k in range(1, 6):
        g.on_sample(k, 0.0)
        g.on_command(cmd(k, k, 1.0), 0.0)
    g.on_sample(6, 0.0)
    assert g.on_sample(7, 0.0) is not None and not g.armed  # tripped at 0.5 A
    g.arm(0.0)
    assert g.on_command(cmd(1, 7, 1.0), 0.0).current_a == pytest.approx(0.1)


def test_a_hostile_sequence_number_does_not_lock_the_controller_out():
    """Issue 19: seq = 2**64 - 1 used to make every later command out of sequence."""
    g = gate(periods=100)
    assert isinstance(g.on_command(cmd(1, 0), 0.0), Output)
    assert g.on_command(cmd(2**64 - 1, 0), 0.0) is RejectReason.OUT_OF_SEQUENCE
    assert g.on_command(cmd(2 + SEQ_WINDOW, 0), 0.0) is RejectReason.OUT_OF_SEQUENCE
    assert isinstance(g.on_command(cmd(2, 0), 0.0), Output)  # the legitimate controller
    assert isinstance(g.on_command(cmd(2 + SEQ_WINDOW, 0), 0.0), Output)  # within the window
    assert g.on_command(cmd(3, 0), 0.0) is RejectReason.OUT_OF_SEQUENCE  # a replay


def test_the_first_command_after_an_arm_may_have_any_sequence_number():
    g = gate()
    assert isinstance(g.on_command(cmd(10**9, 0), 0.0), Output)  # a controller that ran before
    assert isinstance(g.on_command(cmd(10**9 + 1, 0), 0.0), Output)


def test_enable_dropped_releases_the_bench_without_a_trip():
    g = gate(safe_current_a=0.0)
    out = g.on_command(cmd(1, 0, 0.05, enable=False), 0.0)
    assert out == Output(0.0, False, 0)
    assert not g.armed and g.trips == 0 and g.trip_reason == "released by the controller"
    assert g.on_command(cmd(2, 0, 0.05), 0.0) is RejectReason.DISARMED


def test_watchdog_trips_on_the_n_plus_first_sample_and_latches():
    g = gate(periods=3)
    assert isinstance(g.on_command(cmd(1, 0), 0.0), Output)
    assert [g.on_sample(k, 0.0) for k in (1, 2, 3)] == [None, None, None]
    assert g.on_sample(4, 0.0) == Output(0.0, False, 4)
    assert g.trips == 1 and not g.armed
    assert g.on_command(cmd(2, 4), 0.0) is RejectReason.DISARMED
    g.arm(0.0)
    assert isinstance(g.on_command(cmd(1, 4), 0.0), Output)  # re-armed: seq may restart


def test_wall_clock_watchdog():
    g = gate(periods=100, wall=0.05)
    assert g.check_clock(0.04) is None
    assert g.check_clock(0.06) == Output(0.0, False, 0)
    assert "0.060 s" in g.trip_reason and g.clock_deadline_s() is None


def test_the_clock_watchdog_trips_periods_after_the_last_valid_command_when_samples_lag():
    """Real time: samples delayed (none after sample 1) do not hold the watchdog off."""
    g = gate(periods=3)
    g.on_sample(1, 0.001)
    assert isinstance(g.on_command(cmd(1, 1), 0.0012), Output)
    assert g.clock_deadline_s() == pytest.approx(0.0042)
    assert g.check_clock(0.0041) is None
    assert g.check_clock(0.0043) == Output(0.0, False, 1) and g.trips == 1
    assert g.trip_reason == "no valid command for 0.003 s (3.1 periods) by the clock"


def lockstep_gate(stall: float = 10.0) -> CommandGate:
    g = CommandGate(CommandLimits(), WatchdogConfig(periods=3, wall_timeout_s=0.05,
                                                    stall_limit_s=stall), 1e-3, lockstep=True)
    g.arm(0.0)
    g.on_sample(0, 0.0)
    return g


def test_lockstep_waits_for_a_slow_controller_up_to_the_stall_limit_and_names_it():
    g = lockstep_gate(stall=10.0)
    assert g.check_clock(9.9) is None  # far beyond wall_timeout_s: a slow machine, no fault
    assert g.check_clock(10.1) is not None
    assert g.trip_reason == "the controller stalled: no valid command for sample 0 for 10.100 s"


def test_lockstep_names_a_stalled_bench():
    g = lockstep_gate(stall=10.0)
    assert isinstance(g.on_command(cmd(1, 0), 1.0), Output)
    assert g.check_clock(10.9) is None
    assert g.check_clock(11.5) is not None
    assert g.trip_reason == "the bench stalled: no sample after sample 0 for 10.500 s"


def test_trip_counts_only_when_armed():
    g = lockstep_gate()
    assert g.trip("the controller's token is gone") == Output(0.0, False, 0)
    assert g.trip("again") is None and g.trips == 1
    assert g.trip_reason == "the controller's token is gone"


def test_a_command_after_the_next_sample_is_a_deadline_miss_but_accepted():
    g = gate(periods=100)
    g.on_sample(1, 0.0)
    assert isinstance(g.on_command(cmd(1, 1), 0.0), Output) and g.deadline_misses == 0
    g.on_sample(2, 0.0)
    g.on_sample(3, 0.0)
    assert isinstance(g.on_command(cmd(2, 2), 0.0), Output)  # one period late: held over
    assert g.deadline_misses == 1


def saturating(saturated_s=0.005, window_s=0.01, **limits) -> CommandGate:
    """A gate with a saturation guard of ``saturated_s`` in ``window_s`` at 1 kHz."""
    g = CommandGate(CommandLimits(**limits),
                    WatchdogConfig(periods=100, wall_timeout_s=1.0, saturated_s=saturated_s,
                                   saturation_window_s=window_s), 1e-3)
    g.on_sample(0, 0.0)
    g.arm(0.0)
    return g


def drive(g: CommandGate, currents, first_seq=1):
    """Answer each sample with the next current; the output of each boundary (None: no trip)."""
    outs = []
    for k, current in enumerate(currents):
        g.on_command(cmd(first_seq + k, g.latest_sample, current), 0.0)
        outs.append(g.on_sample(g.latest_sample + 1, 0.0))
    return outs


def test_a_current_at_its_limit_beyond_saturated_s_of_the_window_trips():
    g = saturating(current_limit_a=2.0)  # more than 5 of 10 periods at ±2 A: a trip
    outs = drive(g, [3.0] * 5)  # asked beyond the limit: clamped to 2 A, five periods
    assert outs == [None] * 5 and g.armed
    (out,) = drive(g, [3.0], first_seq=6)
    assert out == Output(0.0, False, 6) and not g.armed and g.trips == 1
    assert g.trip_reason == ("the current was at its ±2 A limit for 0.006 s of the last 0.006 s: "
                             "saturated (a limit cycle, or a load the spool cannot move)")


def test_a_limit_cycle_banging_between_the_limits_trips_and_one_below_them_does_not():
    bang = [2.0, 2.0, -2.0, -2.0] * 10  # slew 4 A in a period is beyond 2000 A/s: allow it
    assert drive(saturating(slew_limit_a_s=20_000.0), bang)[5] is not None
    assert drive(saturating(slew_limit_a_s=20_000.0), [1.999, -1.999] * 20) == [None] * 40


def test_the_window_forgets_what_it_no_longer_covers_and_an_arm_clears_it():
    g = saturating()  # 5 in any 10: five at the limit, five off, forever, never trips
    assert drive(g, ([2.0] * 5 + [0.0] * 5) * 4) == [None] * 40
    g = saturating()
    drive(g, [2.0] * 5)
    g.arm(0.0)  # an operator's re-arm: a fresh window
    assert drive(g, [2.0] * 5, first_seq=6) == [None] * 5 and g.armed


def test_saturated_s_equal_to_the_window_never_trips():
    assert drive(saturating(saturated_s=0.01), [2.0] * 50) == [None] * 50
