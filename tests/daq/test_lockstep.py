"""The simulated bench in lock-step: it advances only when the last sample is answered."""

from __future__ import annotations

import time

from daq.config import load_bench_config
from daq.service import DaqService
from daq.wire import COMMAND, SAMPLE, AmplifierCommand, BenchKeys

from .benchsim import Collector, query_json, wait_for, wait_subscribed

KEYS = BenchKeys("bench0")


def test_lockstep_bench_waits_for_each_command(zenoh_pair, channel):
    service_session, client = zenoh_pair
    cfg = load_bench_config(None, **{"bus.channel": channel, "sim.mode": "lockstep"})
    answered = []
    pub = client.declare_publisher(KEYS.command)

    def answer(sample) -> None:
        s = SAMPLE.decode(sample.payload.to_bytes())
        if len(answered) < 200:
            answered.append(s.seq)
            pub.put(COMMAND.encode(AmplifierCommand(len(answered), s.seq, 0, 0.0, True)))

    sub = client.declare_subscriber(KEYS.sample, answer)
    seen = Collector(client, KEYS.sample, SAMPLE)
    with DaqService(cfg, service_session) as daq:
        wait_subscribed(service_session, KEYS.sample)
        wait_subscribed(client, KEYS.command)
        time.sleep(0.2)
        assert seen.drain(0) == []  # not armed: the lock-step bench has not started
        query_json(client, KEYS.arm)
        assert wait_for(lambda: len(answered) == 200, timeout=10)
        time.sleep(0.3)  # the responder is silent now: the bench must wait
        first = [s.seq for s in seen.drain(0)]
        assert first == list(range(201)) and daq.gate.armed
        # the lock-step wall-clock watchdog (2 s) trips; its one safe command moves the bench
        # on by one more sample, then it waits again
        assert wait_for(lambda: daq.gate.trips == 1, timeout=4)
        time.sleep(0.2)
        seqs = [s.seq for s in seen.drain(0)]
        assert seqs == [201]
        assert not daq.gate.armed
    sub.undeclare()
    pub.undeclare()
    seen.close()
