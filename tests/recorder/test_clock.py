"""RunClock: one clock per run, log time = the run's wall-clock origin + bench time."""

from __future__ import annotations

from valvebench.daq.recorder.clock import RESTART_S, RunClock

S = 1_000_000_000  # ns
WALL = 1_798_000_000 * S  # a wall-clock time (ns since the epoch)


def test_the_first_stamp_anchors_bench_time_to_its_arrival():
    clock = RunClock()
    assert clock.unstamped(WALL) == WALL  # before any bench time: the receive time
    assert clock.stamped(5 * S, WALL + 7 * S) == WALL + 7 * S
    assert clock.origin_ns == WALL + 2 * S
    # a lock-step bench: 1 s of bench time took 3 s of wall time, and the log says 1 s
    assert clock.stamped(6 * S, WALL + 10 * S) == WALL + 8 * S


def test_messages_without_a_stamp_are_logged_at_the_bench_now():
    clock = RunClock(origin_ns=WALL)
    clock.stamped(2 * S, 0)
    assert clock.unstamped(WALL + 100 * S) == WALL + 2 * S  # not when it arrived
    clock.stamped(1 * S, 0)  # a late sample keeps its own time and does not move "now" back
    assert clock.unstamped(0) == WALL + 2 * S


def test_a_given_origin_is_kept_and_stamps_keep_their_own_time():
    clock = RunClock(origin_ns=WALL)
    assert [clock.stamped(t, 12345) for t in (0, 3, 1, 2)] == [WALL, WALL + 3, WALL + 1, WALL + 2]
    assert clock.origin_ns == WALL


def test_a_restarted_bench_clock_goes_on_from_the_last_log_time():
    clock = RunClock()
    clock.stamped(100 * S, WALL + 100 * S)
    # the daq restarted: its stamps begin again at 0, arriving (wall) just 1 s later
    back = int((RESTART_S + 1) * S)
    assert clock.stamped(100 * S - back, WALL + 101 * S) == WALL + 101 * S
    assert clock.stamped(100 * S - back + S, 0) == WALL + 102 * S
    assert clock.unstamped(0) == WALL + 102 * S


def test_a_stamp_the_message_carries_gives_the_origin_exactly():
    """The daq's ``stamp`` (origin + stamp_ns) defines the clock, not when it arrived; every
    stamped message of that origin is then logged at its own stamp."""
    clock = RunClock()
    assert clock.unstamped(WALL) == WALL
    assert clock.stamped(5 * S, WALL + 7 * S, wall_ns=WALL + 6 * S) == WALL + 6 * S
    assert clock.origin_ns == WALL + S
    assert clock.stamped(9 * S, WALL + 30 * S, wall_ns=WALL + 10 * S) == WALL + 10 * S
    assert clock.unstamped(WALL + 40 * S) == WALL + 10 * S


def test_an_older_message_without_a_stamp_anchors_at_its_arrival():
    clock = RunClock()
    assert clock.stamped(5 * S, WALL + 7 * S, wall_ns=None) == WALL + 7 * S
    # a later message's own origin (a µs off: the transport latency) does not move the clock
    assert clock.stamped(6 * S, WALL, wall_ns=WALL + 8 * S - 1000) == WALL + 8 * S
    assert clock.origin_ns == WALL + 2 * S


def test_a_restarted_daq_brings_its_origin_unless_time_would_go_back():
    clock = RunClock()
    clock.stamped(100 * S, 0, wall_ns=WALL + 100 * S)
    # the new daq's bench clock starts at 0 two seconds after the last stamp: its origin
    assert clock.stamped(0, 0, wall_ns=WALL + 102 * S) == WALL + 102 * S
    assert clock.origin_ns == WALL + 102 * S
    # another restart whose origin lies before the last log time: the log goes on from there
    clock.stamped(50 * S, 0, wall_ns=WALL + 152 * S)
    assert clock.stamped(0, 0, wall_ns=WALL + 140 * S) == WALL + 152 * S
    assert clock.stamped(S, 0, wall_ns=WALL + 141 * S) == WALL + 153 * S
