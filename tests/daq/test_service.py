"""The daq service end to end: real zenoh sessions on 127.0.0.1, python-can's virtual bus."""

from __future__ import annotations

import math
import threading
import time
from contextlib import contextmanager

import pytest
import zenoh

from valvebench.daq.config import load_bench_config
from valvebench.daq.service import DaqService
from valvebench.daq.wire import COMMAND, EVENT, SAMPLE, AmplifierCommand, BenchKeys
from valvebench.daq.wire.messages import EventKind, RejectReason

from .benchsim import Collector, ScriptedBench, query_json, wait_for, wait_subscribed

KEYS = BenchKeys("bench0")


#: a bench the test plays at its own pace: 10 Hz (the slowest allowed), so that the clock
#: watchdog gives the test up to 1 s for a command; 2 A of slew per period, as at 1 kHz; the
#: tests send up to 20 commands per sample
SLOW_BENCH = {"rate_hz": 10.0, "watchdog.periods": 10, "watchdog.wall_timeout_s": 1.0,
              "command.slew_limit_a_s": 20.0, "command.per_sample": 20}


def scripted_config(channel: str, **extra):
    """A daq on ``channel`` with no simulated bench (the test plays the bench)."""
    return load_bench_config(None, **{"bus.channel": channel, "sim.enabled": False, **extra})


@contextmanager
def armed_scripted(zenoh_pair, channel: str, **extra):
    """(daq service armed on a scripted bench, bench, client session, sample collector);
    ``extra`` overrides SLOW_BENCH."""
    service_session, client = zenoh_pair
    cfg = scripted_config(channel, **{**SLOW_BENCH, **extra})
    bench = ScriptedBench(channel)
    samples = Collector(client, KEYS.sample, SAMPLE)
    try:
        with DaqService(cfg, service_session) as daq:
            wait_subscribed(service_session, KEYS.sample)
            wait_subscribed(client, KEYS.command)
            daq.arm("test")
            yield daq, bench, client, samples
    finally:
        samples.close()
        bench.close()


@pytest.fixture
def scripted(zenoh_pair, channel):
    """:func:`armed_scripted` with SLOW_BENCH."""
    with armed_scripted(zenoh_pair, channel) as parts:
        yield parts


def command(seq, sample_seq, current=0.1, enable=True):
    return COMMAND.encode(AmplifierCommand(seq, sample_seq, time.time_ns(), current, enable))


def test_samples_arrive_in_order_without_gaps_for_5_s(zenoh_pair, channel):
    service_session, client = zenoh_pair
    cfg = load_bench_config(None, **{"bus.channel": channel})  # simulated bench, real time
    seqs = Collector(client, KEYS.sample, SAMPLE)
    with DaqService(cfg, service_session):
        wait_subscribed(service_session, KEYS.sample)
        first = seqs.get(timeout=10).seq
        # 5 s of the 1 kHz bench; a loaded machine takes longer (the simulated bench skips
        # cycles rather than bursting after a stall, daq.sim.node), but never leaves a gap
        got = [s.seq for s in seqs.until(lambda got: len(got) >= 5000, timeout=120)]
    seqs.close()
    assert got == list(range(first + 1, first + 1 + len(got)))


def test_command_reaches_the_bus_as_the_right_frame(scripted):
    daq, bench, client, samples = scripted
    seq = bench.send_cycle(1e-3)
    assert samples.get().position_m == pytest.approx(1e-3, abs=5e-8)
    client.put(KEYS.command, command(1, seq, current=0.5))
    (frame,) = bench.commands(2.0, count=1)
    assert frame["CurrentDemand"] == pytest.approx(0.5, abs=1e-4)
    assert frame["Enable"] == 1 and frame["AnswersAlive"] == seq


@pytest.mark.parametrize("inline", [False, True])
def test_a_same_session_command_is_handled_in_the_publishers_thread_only_inline(
        zenoh_pair, channel, inline):
    """Co-located (``inline``): the command reaches the gate and the bus in the publishing
    thread, before ``put()`` returns; otherwise in a zenoh callback thread of its own."""
    service_session, _ = zenoh_pair
    cfg = scripted_config(channel, **SLOW_BENCH)
    bench = ScriptedBench(channel)
    daq = DaqService(cfg, service_session, inline=inline)
    handled_in = []
    handle = daq._on_command_sample
    daq._on_command_sample = lambda s: (handled_in.append(threading.current_thread()), handle(s))
    try:
        with daq:
            daq.arm("test")
            seq = bench.send_cycle()
            assert wait_for(lambda: daq.gate.latest_sample == seq)
            pub = service_session.declare_publisher(KEYS.command)
            pub.put(command(1, seq, current=0.5))
            handled_when_put_returned = list(handled_in)
            assert wait_for(lambda: handled_in)
            (frame,) = bench.commands(count=1)
            pub.undeclare()
    finally:
        bench.close()
    assert frame["AnswersAlive"] == seq and daq.gate.rejected.total() == 0
    if inline:
        assert handled_when_put_returned == [threading.current_thread()]
    else:
        assert handled_in[0] is not threading.current_thread()


def test_command_is_clamped_in_magnitude_and_slew(scripted):
    daq, bench, client, samples = scripted
    seq = bench.send_cycle()
    samples.get()
    client.put(KEYS.command, command(1, seq, current=3.0))  # beyond the 2 A limit, slew 2 A/period
    (frame,) = bench.commands(2.0, count=1)
    assert frame["CurrentDemand"] == pytest.approx(2.0, abs=1e-4)
    seq = bench.send_cycle()
    samples.get()
    client.put(KEYS.command, command(2, seq, current=-2.0))  # −4 A in one period: slew-limited
    (frame,) = bench.commands(2.0, count=1)
    assert frame["CurrentDemand"] == pytest.approx(0.0, abs=1e-4)


def test_watchdog_trips_within_n_plus_one_periods_and_stays_tripped(zenoh_pair, channel):
    service_session, client = zenoh_pair
    n = 3
    cfg = scripted_config(channel, **{**SLOW_BENCH, "watchdog.periods": n})
    bench = ScriptedBench(channel)
    samples = Collector(client, KEYS.sample, SAMPLE)
    events = Collector(client, KEYS.event, EVENT)
    with DaqService(cfg, service_session) as daq:
        wait_subscribed(service_session, KEYS.sample)
        wait_subscribed(client, KEYS.command)
        daq.arm("test")
        for k in range(5):  # a healthy loop
            seq = bench.send_cycle()
            samples.get()
            client.put(KEYS.command, command(k + 1, seq))
            assert bench.commands(2.0, count=1)[0]["Enable"] == 1
        last_answered = seq
        for _ in range(n + 1):  # the controller goes silent (the clock allows n periods)
            bench.send_cycle()
            samples.get()
        frames_after_stop = bench.commands(2.0, count=1) + bench.commands(0.05)
        assert [f["Enable"] for f in frames_after_stop] == [0], frames_after_stop
        assert frames_after_stop[0]["AnswersAlive"] == last_answered + n + 1
        assert frames_after_stop[0]["CurrentDemand"] == 0.0
        assert wait_for(lambda: any(e.kind == EventKind.WATCHDOG_TRIP for e in events.drain(0)))
        for k in range(3):  # fresh valid commands do not resume it
            seq = bench.send_cycle()
            samples.get()
            client.put(KEYS.command, command(100 + k, seq))
            assert all(f["Enable"] == 0 for f in bench.commands(0.05))
        assert query_json(client, KEYS.status)["rejected_commands"]["DISARMED"] == 3
        assert query_json(client, KEYS.arm, {"by": "test"})["armed"] is True
        seq = bench.send_cycle()
        samples.get()
        client.put(KEYS.command, command(1, seq, current=0.2))  # a restarted controller
        frames = bench.commands(2.0, count=1)
        assert frames[-1]["Enable"] == 1 and frames[-1]["CurrentDemand"] == pytest.approx(0.2)
        assert daq.gate.trips == 1
    for c in (samples, events):
        c.close()
    bench.close()


def test_a_current_held_at_its_limit_trips_the_saturation_guard(zenoh_pair, channel):
    """Finite commands within the limits, but the current sits at its 2 A limit: more than 5 of
    the last 10 periods (10 Hz bench) and the daq drops enable and says why."""
    guard = {"watchdog.saturation_window_s": 1.0, "watchdog.saturated_s": 0.5}
    with armed_scripted(zenoh_pair, channel, **guard) as (daq, bench, client, samples):
        events = Collector(client, KEYS.event, EVENT)
        enables = []
        for k in range(7):  # the current in force at 6 boundaries once the 7th sample is out
            seq = bench.send_cycle()
            samples.get()
            client.put(KEYS.command, command(k + 1, seq, current=2.5))  # clamped to 2 A
            enables.append(bench.commands(2.0, count=1)[0]["Enable"])
        assert enables == [1] * 6 + [0]
        got = events.until(lambda got: any(e.kind == EventKind.WATCHDOG_TRIP for e in got))
        (trip,) = [e for e in got if e.kind == EventKind.WATCHDOG_TRIP]
        assert trip.detail.startswith("the current was at its ±2 A limit for 0.600 s of the last")
        status = query_json(client, KEYS.status)
        assert not status["armed"] and status["watchdog_trips"] == 1
        events.close()


def test_the_clock_watchdog_trips_after_n_periods_when_the_samples_stop(zenoh_pair, channel):
    """Issue 15: by the clock, not by the sample count (no sample follows the answered one);
    100 periods of 1 ms (and a 1 s wall timeout), so that the test can answer in time."""
    service_session, client = zenoh_pair
    cfg = scripted_config(channel, **{"watchdog.periods": 100, "watchdog.wall_timeout_s": 1.0})
    bench = ScriptedBench(channel)
    with DaqService(cfg, service_session) as daq:
        wait_subscribed(client, KEYS.command)
        daq.arm("test")
        seq = bench.send_cycle()
        assert wait_for(lambda: daq.gate.latest_sample == seq)
        client.put(KEYS.command, command(1, seq, current=0.5))
        frames = bench.commands(2.0, count=2)  # the command, then the safe one
        assert [(f["Enable"], f["AnswersAlive"]) for f in frames] == [(1, seq), (0, seq)]
        assert daq.gate.trips == 1 and daq.gate.trip_reason.endswith("periods) by the clock")
    bench.close()


def test_invalid_commands_never_reach_the_bus(scripted):
    daq, bench, client, samples = scripted
    for k in range(4):
        bench.send_cycle()
        samples.get()
    latest = bench.k
    client.put(KEYS.command, command(10, latest, current=0.25))  # valid
    assert len(bench.commands(2.0, count=1)) == 1
    bad = [command(11, latest, current=math.nan), command(12, latest, current=math.inf),
           command(13, latest, current=-math.inf), command(14, latest, current=5.0),
           command(15, latest, current=-3.3),
           command(10, latest, current=0.3),  # replayed sequence number
           command(9, latest, current=0.3),  # older sequence number
           command(16, latest - 1, current=0.3),  # answers an older sample than accepted
           command(17, latest + 1, current=0.3),  # a sample that does not exist yet
           b"\x00\x01\x00\x00garbage"]  # malformed payload
    for payload in bad:
        client.put(KEYS.command, payload)
    assert wait_for(lambda: daq.gate.rejected.total() == len(bad))
    assert bench.commands(0.05) == []
    for k in range(3):
        bench.send_cycle()
        samples.get()
    client.put(KEYS.command, command(18, latest, current=0.3))  # 3 periods old: stale
    assert wait_for(lambda: daq.gate.rejected.total() == len(bad) + 1)
    assert bench.commands(0.05) == []
    rejected = query_json(client, KEYS.status)["rejected_commands"]
    assert rejected == {"NON_FINITE": 3, "OUT_OF_RANGE": 2, "OUT_OF_SEQUENCE": 3,
                        "FUTURE_SAMPLE": 1, "MALFORMED": 1, "STALE": 1}


@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_the_daq_token_means_ready(zenoh_pair, channel, mode):
    """Issue 15: the token appears only once the bus is open, the subscriptions declared and the
    bench started (the lock-step bench's plant loaded; it starts on the first arm)."""
    service_session, client = zenoh_pair
    cfg = load_bench_config(None, **{"bus.channel": channel, "sim.mode": mode})
    daq = DaqService(cfg, service_session)
    seen = []

    def on_token(sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            seen.append({"acquisition": daq.acquisition.running, "timer": daq._timer.is_alive(),
                         "bench": daq.sim is not None and (daq.sim.started or mode == "lockstep")})

    token_sub = client.liveliness().declare_subscriber(KEYS.alive("daq"), on_token)
    try:
        with daq:
            assert wait_for(lambda: seen, timeout=10)
            pub = client.declare_publisher(KEYS.command)  # declared before the token: known
            subscribed = pub.matching_status.matching
            pub.undeclare()
    finally:
        token_sub.undeclare()
    assert seen[0] == {"acquisition": True, "timer": True, "bench": True} and subscribed


def test_many_commands_per_sample_never_exceed_one_periods_slew_on_the_bus(zenoh_pair, channel):
    """Issue 19: 20 commands answering one sample got 20 periods' worth of slew (2.0 A in one
    period with a 0.1 A limit). Checked on the command frames the bench receives."""
    service_session, client = zenoh_pair
    step = 0.1  # A per period: 1 A/s at 10 Hz
    cfg = scripted_config(channel, **{**SLOW_BENCH, "command.slew_limit_a_s": 1.0})
    bench = ScriptedBench(channel)
    samples = Collector(client, KEYS.sample, SAMPLE)
    per_sample, n = [], 0
    with DaqService(cfg, service_session) as daq:
        wait_subscribed(service_session, KEYS.sample)
        wait_subscribed(client, KEYS.command)
        daq.arm("test")
        for k in range(4):
            seq = bench.send_cycle()
            samples.get()
            for _ in range(20):  # all pulling one way: +2 A, then -2 A at the next sample
                n += 1
                client.put(KEYS.command, command(n, seq, current=2.0 if k % 2 == 0 else -2.0))
            per_sample.append([f["CurrentDemand"] for f in bench.commands(2.0, count=20)])
        assert daq.gate.rejected.total() == 0
    samples.close()
    bench.close()
    in_force = 0.0  # the current at each sample boundary: the last one sent before it
    for currents in per_sample:
        assert len(currents) == 20
        assert max(abs(c - in_force) for c in currents) <= step + 1e-4, (in_force, currents)
        in_force = currents[-1]


def test_a_hostile_sequence_number_does_not_lock_out_the_next_legitimate_command(scripted):
    """Issue 19: one command with seq 2**64 - 1 made every later command out of sequence."""
    daq, bench, client, samples = scripted
    seq = bench.send_cycle()
    samples.get()
    client.put(KEYS.command, command(1, seq, current=0.1))
    client.put(KEYS.command, command(2**64 - 1, seq, current=0.2))  # hostile
    client.put(KEYS.command, command(2, seq, current=0.3))  # the controller goes on
    frames = bench.commands(2.0, count=2)
    assert [f["CurrentDemand"] for f in frames] == pytest.approx([0.1, 0.3], abs=1e-4)
    assert dict(daq.gate.rejected) == {RejectReason.OUT_OF_SEQUENCE: 1}


def test_a_flood_from_another_session_is_read_at_most_per_sample_commands_a_sample(
        zenoh_pair, channel):
    """Issue 19: of 500 commands for one sample the daq reads ``command.per_sample``; the rest
    wait in zenoh's ring (the oldest overwritten) and what is left of them is read on the next
    sample's budget, in order, judged by the gate as late commands; then a fresh command is
    taken again."""
    with armed_scripted(zenoh_pair, channel, **{"command.per_sample": 4}) as parts:
        daq, bench, client, samples = parts
        seq = bench.send_cycle()
        samples.get()
        for n in range(1, 501):
            client.put(KEYS.command, command(n, seq, current=0.001 * n))
        first = [round(f["CurrentDemand"] * 1000) for f in bench.commands(2.0, count=4)]
        assert bench.commands(0.05) == []  # the budget is used up until the next sample
        seq = bench.send_cycle()
        samples.get()
        client.put(KEYS.command, command(1000, seq, current=0.9))
        later: list[int] = []
        for _ in range(3):  # the left-overs take the budget first; stale after two periods
            later += [round(f["CurrentDemand"] * 1000) for f in bench.commands(0.5)]
            if later and later[-1] == 900:
                break
            bench.send_cycle()
            samples.get()
        assert later[-1] == 900, later
        read = first + later[:-1]
        assert read == sorted(read) and len(set(read)) == len(read) and 1 <= read[0]
        assert read[-1] <= 500 and len(later) - 1 <= 4  # at most a budget of left-overs
        assert daq.gate.rejected.total() == 0 and daq.budget.dropped == 0
        assert query_json(client, KEYS.status)["command_budget_used_up"] >= 1


def test_a_flood_from_the_daqs_own_session_is_dropped_unread_and_counted(zenoh_pair, channel):
    """Issue 19: session-local commands (the co-located controller's) beyond
    ``command.per_sample`` since the latest sample cost nothing but a count; the next sample
    opens the budget again."""
    with armed_scripted(zenoh_pair, channel, **{"command.per_sample": 4}) as parts:
        daq, bench, client, samples = parts
        local = daq.session
        seq = bench.send_cycle()
        samples.get()
        for n in range(1, 51):
            local.put(KEYS.command, command(n, seq, current=0.01 * n))
        assert wait_for(lambda: daq.budget.dropped == 46)
        assert [f["CurrentDemand"] for f in bench.commands(2.0, count=4)] == \
            pytest.approx([0.01, 0.02, 0.03, 0.04], abs=1e-4)
        assert bench.commands(0.05) == [] and daq.gate.rejected.total() == 0
        seq = bench.send_cycle()
        samples.get()
        local.put(KEYS.command, command(51, seq, current=0.5))
        (frame,) = bench.commands(2.0, count=1)
        assert frame["CurrentDemand"] == pytest.approx(0.5, abs=1e-4)
        status = query_json(client, KEYS.status)
        assert status["commands_dropped"] == 46 and status["command_budget_used_up"] == 1
