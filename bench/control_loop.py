"""Benchmark: controller step cost, and the real-time 1 kHz loop across processes and co-located.

1. Step cost: :meth:`ControlLoop.answer` per law on samples of an offline run (median, p99, µs).
2. Raw zenoh round trip between two processes on 127.0.0.1 (ping-pong of a sample-sized
   payload), measured in this same command, as the baseline of the loop latency.
3. Cross-process real-time loop: ``valvebench daq`` (simulated bench, real time) and
   ``valvebench controller`` as two processes; the daq's own counters give the deadline-miss
   rate (commands that arrived after the next sample) and the sample→command latency at the
   daq (CAN frame received → command accepted), p50/p99.
4. Co-located: daq and controller in one process on one zenoh session (``--with-daq``).

    python bench/control_loop.py [--seconds 20]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import numpy as np
import zenoh

from controller.setup import load_named_profile, make_loop
from daq.bench_cli import query
from daq.config import load_bench_config
from daq.sim.offline import OfflineBench
from daq.sim.plant import make_plant
from daq.wire import BenchKeys

PONG = """
import sys, zenoh, json
c = zenoh.Config()
c.insert_json5("mode", '"peer"'); c.insert_json5("scouting/multicast/enabled", "false")
c.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
with zenoh.open(c) as s:
    pub = s.declare_publisher("bench/pong", express=True)
    sub = s.declare_subscriber("bench/ping", lambda m: pub.put(m.payload))
    print("ready", flush=True); sys.stdin.readline()
"""


def step_cost(law: str, n: int = 5000) -> tuple[float, float]:
    loop = make_loop(law, load_named_profile("paper_sine_random_phase", 0, 60.0))
    bench = OfflineBench(make_plant(None, seed=0), load_bench_config())
    costs = []
    for _ in range(n):
        t0 = time.perf_counter_ns()
        command, _ = loop.answer(bench.sample)
        costs.append(time.perf_counter_ns() - t0)
        bench.command(command)
    a = np.array(costs[500:]) / 1e3
    return float(np.median(a)), float(np.percentile(a, 99))


def zenoh_round_trip(endpoint: str, n: int = 2000) -> tuple[float, float]:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    with zenoh.open(conf) as s:
        pong = subprocess.Popen([sys.executable, "-c", PONG, endpoint], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, text=True)
        try:
            assert pong.stdout.readline().strip() == "ready"
            import queue
            q: queue.Queue = queue.Queue()
            s.declare_subscriber("bench/pong", lambda m: q.put(time.perf_counter_ns()))
            pub = s.declare_publisher("bench/ping", express=True)
            time.sleep(1.0)
            rtts = []
            for _ in range(n):
                t0 = time.perf_counter_ns()
                pub.put(b"x" * 70)
                rtts.append(q.get(timeout=2) - t0)
                time.sleep(0.001)
        finally:
            pong.stdin.write("\n")
            pong.stdin.close()
            pong.wait(5)
    a = np.array(rtts[100:]) / 1e3
    return float(np.median(a)), float(np.percentile(a, 99))


def run_loop(seconds: float, colocated: bool, endpoint: str) -> dict:
    keys = BenchKeys("bench-loop")
    base = [sys.executable, "-m", "daq.cli", "--log-level", "WARNING"]
    ctl_args = ["controller", "--bench-id", keys.bench_id, "--law", "adaptive",
                "--duration", str(seconds * 10)]
    procs = []
    if colocated:
        procs.append(subprocess.Popen(base + ctl_args + ["--with-daq", "--listen", endpoint]))
    else:
        procs.append(subprocess.Popen(base + ["daq", "--bench-id", keys.bench_id,
                                              "--listen", endpoint]))
        procs.append(subprocess.Popen(base + ctl_args + ["--connect", endpoint]))
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    try:
        with zenoh.open(conf) as s:
            end = time.monotonic() + 30
            while len(list(s.liveliness().get(keys.alive_all))) < 2:
                assert time.monotonic() < end, "services did not start"
                time.sleep(0.2)
            before = query(s, keys.status)
            query(s, keys.arm, {"by": "benchmark"})
            end = time.monotonic() + seconds * 0.8
            while time.monotonic() < end:  # a trip is counted, then re-armed (a new run)
                time.sleep(0.25)
                if not query(s, keys.status)["armed"]:
                    query(s, keys.arm, {"by": "benchmark"})
            after = query(s, keys.status)
    finally:
        for p in procs:
            p.terminate()
            p.wait(10)
    return {"samples": after["samples"] - before["samples"],
            "misses": after["deadline_misses"] - before["deadline_misses"],
            "trips": after["watchdog_trips"] - before["watchdog_trips"],
            "latency_us": after.get("latency_us", {})}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=20.0)
    args = p.parse_args()
    print(f"machine: {platform.node()} {platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}")
    for law in ("pid", "feedforward", "adaptive"):
        med, p99 = step_cost(law)
        print(f"step cost {law:<12} median {med:6.1f} µs   p99 {p99:6.1f} µs")
    port = 18000 + os.getpid() % 1000
    med, p99 = zenoh_round_trip(f"tcp/127.0.0.1:{port}")
    print(f"raw zenoh round trip (2 processes, 70 B): median {med:.0f} µs  p99 {p99:.0f} µs")
    for colocated in (False, True):
        r = run_loop(args.seconds, colocated, f"tcp/127.0.0.1:{port + 1 + colocated}")
        lat = r["latency_us"]
        name = "co-located  " if colocated else "two processes"
        print(f"1 kHz loop, {name}: {r['samples']} samples, deadline misses {r['misses']} "
              f"({100 * r['misses'] / max(r['samples'], 1):.2f} %), watchdog trips "
              f"{r['trips']}, sample→command latency p50 {lat.get('p50', float('nan')):.0f} µs"
              f" p99 {lat.get('p99', float('nan')):.0f} µs")


if __name__ == "__main__":
    main()
