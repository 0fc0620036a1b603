"""The simulated bench in lock-step: it advances only when the last sample is answered, and
its watchdog waits for a live controller (issue 15): a stall limit, and the controller's token."""

from __future__ import annotations

import time

import zenoh

from valvebench.daq.config import load_bench_config
from valvebench.daq.service import DaqService
from valvebench.daq.wire import COMMAND, SAMPLE, TRUTH, AmplifierCommand, BenchKeys, Time

from ..conftest import free_port, loopback_config
from .benchsim import Collector, query_json, wait_for, wait_subscribed

KEYS = BenchKeys("bench0")


class Responder:
    """A controller on ``session``: answers the first ``count`` samples with valid commands."""

    def __init__(self, session: zenoh.Session, count: int):
        self.answered: list[int] = []
        self.count = count
        self._pub = session.declare_publisher(KEYS.command)
        self._sub = session.declare_subscriber(KEYS.sample, self._answer)

    def _answer(self, sample: zenoh.Sample) -> None:
        s = SAMPLE.decode(sample.payload.to_bytes())
        if len(self.answered) < self.count:
            self.answered.append(s.seq)
            self._pub.put(COMMAND.encode(AmplifierCommand(len(self.answered), s.seq, 0, 0.0,
                                                          True)))

    def close(self) -> None:
        self._sub.undeclare()
        self._pub.undeclare()


def lockstep_config(channel: str, **extra):
    return load_bench_config(None, **{"bus.channel": channel, "sim.mode": "lockstep", **extra})


def test_lockstep_bench_waits_for_each_command_and_for_a_slow_controller(zenoh_pair, channel):
    """No wall-clock timer: a controller silent far beyond ``wall_timeout_s`` trips only at the
    stall limit, whose reason names the controller and the sample it did not answer."""
    service_session, client = zenoh_pair
    cfg = lockstep_config(channel, **{"watchdog.stall_limit_s": 1.0})
    responder = Responder(client, 200)
    seen = Collector(client, KEYS.sample, SAMPLE)
    with DaqService(cfg, service_session) as daq:
        wait_subscribed(service_session, KEYS.sample)
        wait_subscribed(client, KEYS.command)
        assert seen.items.empty()  # not armed: the lock-step bench has not started
        query_json(client, KEYS.arm)
        assert wait_for(lambda: daq.gate.trips == 1, timeout=10)
        assert daq.gate.trip_reason.startswith(
            "the controller stalled: no valid command for sample 200 for 1.")
        # the one safe command of the trip moves the bench on by one more sample, then it waits
        assert wait_for(lambda: seen.items.qsize() == 202)
        assert [s.seq for s in seen.drain(0.05)] == list(range(202))
        assert responder.answered == list(range(200)) and not daq.gate.armed
    responder.close()
    seen.close()


def test_lockstep_trips_when_the_controllers_liveliness_token_goes(channel):
    """A controller process that dies (its session closes) without a release: its token goes,
    the daq drops enable at once, although the stall limit is an hour."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    cfg = lockstep_config(channel, **{"watchdog.stall_limit_s": 3600.0})
    with zenoh.open(loopback_config(listen=endpoint)) as service_session, \
            DaqService(cfg, service_session) as daq:
        controller = zenoh.open(loopback_config(connect=endpoint))
        try:
            token = controller.liveliness().declare_token(KEYS.alive("controller"))  # noqa: F841
            responder = Responder(controller, 50)
            wait_subscribed(service_session, KEYS.sample)
            wait_subscribed(controller, KEYS.command)
            daq.arm("test")
            assert wait_for(lambda: len(responder.answered) == 50, timeout=10)
            assert daq.gate.armed
        finally:
            controller.close()  # as its process dies: no release, no undeclare
        assert wait_for(lambda: daq.gate.trips == 1, timeout=10)
        assert daq.gate.trip_reason == \
            f"the controller's liveliness token {KEYS.alive('controller')} is gone"


def test_samples_and_truth_carry_the_daqs_clock(zenoh_pair, channel):
    """The daq stamps every sample and the simulated bench's truth with one origin, the wall
    time at which its bench clock started (the lock-step bench starts when armed):
    ``stamp`` = origin + ``stamp_ns``, as ROS 2's builtin_interfaces/Time."""
    service_session, client = zenoh_pair
    responder = Responder(client, 30)
    samples, truths = Collector(client, KEYS.sample, SAMPLE), Collector(client, KEYS.truth, TRUTH)
    with DaqService(lockstep_config(channel), service_session) as daq:
        wait_subscribed(service_session, KEYS.sample)
        wait_subscribed(client, KEYS.command)
        assert daq.origin.ns is None  # not armed: the bench clock has not started
        before = time.time_ns()
        query_json(client, KEYS.arm)
        got = samples.until(lambda s: len(s) >= 30)
        truth = truths.until(lambda t: len(t) >= 30)
    origin = daq.origin.ns
    assert origin is not None and before <= origin <= time.time_ns()
    assert {type(m.stamp) for m in got + truth} == {Time}
    assert {m.stamp.ns - m.stamp_ns for m in got + truth} == {origin}
    assert [m.stamp_ns for m in truth[:30]] == [m.stamp_ns for m in got[:30]]  # one clock
    responder.close()
    samples.close()
    truths.close()


def test_closing_while_events_are_published_from_other_threads(channel):
    """Events come from zenoh's callback threads (a trip when a token goes) while the service
    closes: close() never meets a publisher in use (zenoh's "Already borrowed"), and events
    after it are only logged (20 closes, each with 4 threads emitting)."""
    import threading

    from valvebench.daq.wire import EventKind

    for _ in range(20):
        with zenoh.open(loopback_config()) as session:
            daq = DaqService(lockstep_config(channel), session).start()
            stop = threading.Event()

            def emit() -> None:
                while not stop.is_set():
                    daq.events.emit(EventKind.WATCHDOG_TRIP, detail="test")  # never rate-limited

            threads = [threading.Thread(target=emit) for _ in range(4)]
            for t in threads:
                t.start()
            try:
                daq.close()
            finally:
                stop.set()
                for t in threads:
                    t.join(10)
            assert not any(t.is_alive() for t in threads)
