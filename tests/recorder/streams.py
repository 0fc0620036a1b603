"""The bench's stream for recorder tests: samples, truth, state and commands at 1 kHz."""

from __future__ import annotations

import time

import zenoh

from valvebench.daq.wire import COMMAND, SAMPLE, STATE, TRUTH, BenchKeys, Time
from valvebench.daq.wire.messages import AmplifierCommand, BenchSample, ControllerState, SimTruth

RATE_HZ = 1000


def publish(session: zenoh.Session, keys: BenchKeys, seconds: float, full: bool) -> int:
    """Publish at 1 kHz for ``seconds`` (samples; with ``full`` also truth, state, command:
    the whole bench stream); returns the number of ticks."""
    block = zenoh.CongestionControl.BLOCK
    topics = (keys.sample, keys.truth, keys.state, keys.command) if full else (keys.sample,)
    pubs = [session.declare_publisher(k, congestion_control=block) for k in topics]
    start, n, origin_ns = time.monotonic(), 0, time.time_ns()  # bench time 0
    while (t := n / RATE_HZ) < seconds:
        now, stamp = time.time_ns(), Time.of_ns(origin_ns + n * 10**6)
        payloads = [SAMPLE.encode(BenchSample(n, n * 10**6, stamp, now, 1e-3, 2e6, 1e6, 0.1,
                                              n & 255, 1)),
                    TRUTH.encode(SimTruth(n * 10**6, stamp, *[0.5] * 14)),
                    STATE.encode(ControllerState(n, n * 10**6, stamp, *[0.25] * 16, 3)),
                    COMMAND.encode(AmplifierCommand(n, n, now, 0.1, True))]
        for pub, payload in zip(pubs, payloads):
            pub.put(payload)
        n += 1
        if (delay := start + t - time.monotonic()) > 0:
            time.sleep(delay)
    for pub in pubs:
        pub.undeclare()
    return n
