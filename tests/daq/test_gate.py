"""CommandGate: validation, clamping and the watchdog as pure logic."""

from __future__ import annotations

import math

import pytest

from daq.actuation import CommandGate, Output
from daq.config import CommandLimits, WatchdogConfig
from daq.wire import AmplifierCommand
from daq.wire.messages import RejectReason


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


def test_slew_limit_scales_with_the_periods_between_answered_samples():
    g = gate(periods=100, slew_limit_a_s=100.0)  # 0.1 A per period
    assert g.on_command(cmd(1, 0, 1.0), 0.0).current_a == pytest.approx(0.1)
    for k in range(1, 4):
        g.on_sample(k, 0.0)
    assert g.on_command(cmd(2, 3, 1.0), 0.0).current_a == pytest.approx(0.4)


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
    g = gate(wall=0.05)
    assert g.check_wall(0.04) is None
    assert g.check_wall(0.06) == Output(0.0, False, 0)
    assert "0.060 s" in g.trip_reason


def test_a_command_after_the_next_sample_is_a_deadline_miss_but_accepted():
    g = gate(periods=100)
    g.on_sample(1, 0.0)
    assert isinstance(g.on_command(cmd(1, 1), 0.0), Output) and g.deadline_misses == 0
    g.on_sample(2, 0.0)
    g.on_sample(3, 0.0)
    assert isinstance(g.on_command(cmd(2, 2), 0.0), Output)  # one period late: held over
    assert g.deadline_misses == 1
