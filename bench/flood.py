"""Benchmark: the daq under a command flood (issue 19).

``valvebench daq`` (simulated bench, real time, 1 kHz) runs in its own process and this one is
its controller: armed, it answers every sample over zenoh (loopback, scouting off). The same
run measures a window without flood, then a window in which a third process floods the command
key with ``--rate`` commands/s for ``--seconds`` (each a rejected command: ``seq`` 0). Reported
per window: samples received per second (and as a share of nominal), the daq's CPU (share of
one core, from ``/proc/<pid>/stat``), and at the end the daq's counters (commands dropped
unread, rejected, watchdog trips).

    python bench/flood.py [--rate 50000] [--seconds 5]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import zenoh

from daq.bench_cli import query
from daq.wire import COMMAND, SAMPLE, AmplifierCommand, BenchKeys
from daq.zconf import free_loopback_port, loopback_peer

KEYS = BenchKeys("flood")

FLOODER = """
import sys, time, zenoh, json
from daq.wire import COMMAND, AmplifierCommand
endpoint, key, rate, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
payload = COMMAND.encode(AmplifierCommand(0, 0, 0, 0.0, True))
with zenoh.open(conf) as s:
    pub = s.declare_publisher(key)
    print("ready", flush=True)
    sys.stdin.readline()
    t0, sent = time.perf_counter(), 0
    while (now := time.perf_counter() - t0) < seconds:
        while sent < rate * now:
            pub.put(payload)
            sent += 1
        time.sleep(0.0005)
    print(sent, flush=True)
"""


def cpu_s(pid: int) -> float:
    """User + system CPU time of process ``pid`` (s)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Controller:
    """Answers every sample with a valid command; counts samples."""

    def __init__(self, session: zenoh.Session):
        self.samples = 0
        self._seq = 0
        self._pub = session.declare_publisher(KEYS.command)
        self._sub = session.declare_subscriber(KEYS.sample, self._answer)

    def _answer(self, sample: zenoh.Sample) -> None:
        s = SAMPLE.decode(sample.payload.to_bytes())
        self.samples += 1
        self._seq += 1
        self._pub.put(COMMAND.encode(AmplifierCommand(self._seq, s.seq, 0, 0.1, True)))

    def close(self) -> None:
        self._sub.undeclare()  # the publisher goes with the session (a callback may still run)


def window(daq_pid: int, controller: Controller, seconds: float) -> dict:
    """Samples per second and the daq's CPU share over ``seconds``."""
    n0, c0, t0 = controller.samples, cpu_s(daq_pid), time.perf_counter()
    time.sleep(seconds)
    n1, c1, t1 = controller.samples, cpu_s(daq_pid), time.perf_counter()
    return {"sample_rate_hz": round((n1 - n0) / (t1 - t0), 1),
            "share_of_nominal": round((n1 - n0) / (t1 - t0) / 1000.0, 4),
            "daq_cpu_share": round((c1 - c0) / (t1 - t0), 3)}


def run(rate: float, seconds: float) -> dict:
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    daq = subprocess.Popen([sys.executable, "-m", "daq.cli", "daq", "--bench-id", KEYS.bench_id,
                            "--listen", endpoint, "--channel", f"flood-{os.getpid()}",
                            "--duration", str(4 * seconds + 60)],
                           stderr=subprocess.DEVNULL)
    flooder = subprocess.Popen([sys.executable, "-c", FLOODER, endpoint, KEYS.command,
                                str(rate), str(seconds)], stdin=subprocess.PIPE,
                               stdout=subprocess.PIPE, text=True)
    try:
        with zenoh.open(loopback_peer(connect=endpoint)) as session:
            end = time.monotonic() + 60
            while not list(session.liveliness().get(KEYS.alive("daq"))):
                if time.monotonic() > end:
                    raise RuntimeError("the daq did not come up within 60 s")
                time.sleep(0.1)
            controller = Controller(session)
            assert flooder.stdout.readline().strip() == "ready"
            query(session, KEYS.arm, {"by": "bench/flood.py"})
            time.sleep(1.0)  # settle: the loop running armed
            quiet = window(daq.pid, controller, seconds)
            flooder.stdin.write("go\n")
            flooder.stdin.flush()
            flood = window(daq.pid, controller, seconds)
            sent = int(flooder.stdout.readline())
            status = query(session, KEYS.status)
            controller.close()
    finally:
        for proc in (flooder, daq):
            proc.terminate()
            proc.wait(timeout=10)
    flood["commands_sent_per_s"] = round(sent / seconds)
    return {"no_flood": quiet, "flood": flood,
            "daq": {k: status.get(k) for k in ("commands_dropped", "rejected_commands",
                                           "watchdog_trips", "armed", "trip_reason")},
            "cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rate", type=float, default=50_000.0, help="flood commands per second")
    p.add_argument("--seconds", type=float, default=5.0, help="length of each window (s)")
    args = p.parse_args()
    if not (0 < args.seconds <= 60 and 0 < args.rate <= 1e6):
        p.error("need 0 < --seconds <= 60 and 0 < --rate <= 1e6")
    print(json.dumps(run(args.rate, args.seconds), indent=1))


if __name__ == "__main__":
    main()
