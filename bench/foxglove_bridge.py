"""Benchmark: the CPU share of ``valvebench foxglove`` forwarding a 1 kHz real-time bench.

1. Per message, in this process: the bridge's forward (payload copy out of zenoh, receive
   time, the SDK's log call) on a sample-sized payload, with no client and with one Foxglove
   WebSocket client subscribed (median and p99, µs).
2. A real-time simulated bench at 1 kHz (``valvebench controller --with-daq --arm``: daq and
   controller in one process, samples, states, truth and commands at 1 kHz each) and, as
   processes on the same bench: ``valvebench foxglove`` with a Foxglove WebSocket client (in
   this process, subscribed to every channel) and, as the baseline, ``valvebench monitor
   --no-screen`` (which decodes samples, states and events). Reported per process: CPU time
   (user + system, from /proc) over wall time, in % of one core, over the same window; and the
   messages the client received per second.

    python bench/foxglove_bridge.py [--seconds 20] [--warmup 5]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import zenoh

from valvebench.analysis import foxglove as bridge
from valvebench.daq.wire import SAMPLE, BenchKeys, BenchSample, Time
from valvebench.daq.zconf import free_loopback_port, loopback_peer

ROOT = Path(__file__).resolve().parents[1]
TICK = os.sysconf("SC_CLK_TCK")


def machine() -> str:
    return (f"machine: {platform.node()} {platform.machine()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}; load average (1, 5, 15 min): {os.getloadavg()}")


def cpu_s(pid: int) -> float:
    """User + system CPU time of process ``pid`` so far (s)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


class Client:
    """A Foxglove WebSocket client in a thread: subscribes to every channel, counts messages."""

    def __init__(self, url: str):
        self.url, self.count, self.ready = url, 0, threading.Event()
        self.per_topic: dict[str, int] = {}
        self._topics: dict[int, str] = {}  # subscription id → topic
        self._stop = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._main()), daemon=True)
        self._thread.start()

    async def _main(self) -> None:
        from websockets.asyncio.client import connect

        async with connect(self.url, subprotocols=["foxglove.sdk.v1"],  # type: ignore[list-item]
                           max_size=None) as ws:
            while not self._stop.is_set():
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.5)
                except asyncio.TimeoutError:
                    continue
                if isinstance(frame, bytes):
                    if frame[0] == 1:
                        self.count += 1
                        topic = self._topics[int.from_bytes(frame[1:5], "little")]
                        self.per_topic[topic] = self.per_topic.get(topic, 0) + 1
                    continue
                msg = json.loads(frame)
                if msg["op"] == "advertise":
                    subs = [{"id": i, "channelId": ch["id"]}
                            for i, ch in enumerate(msg["channels"], 1)]
                    self._topics.update({i: ch["topic"] for i, ch in enumerate(msg["channels"], 1)})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    self.ready.set()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)


class FakeSample:
    """What the forward reads of a zenoh sample: its payload."""

    def __init__(self, payload: bytes):
        self.payload = zenoh.ZBytes(payload)


def per_message_us(n: int = 20000) -> dict[str, tuple[float, float]]:
    """Median and p99 (µs) of one forward, with no client and with one subscribed client."""
    import foxglove

    context = foxglove.Context()
    fox = bridge.Bridge(BenchKeys("bench-fox"), context)
    server = bridge.start_server("127.0.0.1", 0, context, bridge.listener(fox), backlog=n * 2)
    sample = FakeSample(SAMPLE.encode(BenchSample(1, 2, Time(3, 4), 5, 1e-3, 1e6, 2e6, 0.1, 1, 1)))
    forward = fox.forwards[fox.keys.sample]
    out = {}
    try:
        for label in ("no client", "one client"):
            if label == "one client":
                client = Client(f"ws://127.0.0.1:{server.port}")
                client.ready.wait(30)
                time.sleep(0.5)  # the subscription reaches the server after the advertise
            times = []
            for _ in range(n):
                t0 = time.perf_counter_ns()
                forward(sample)  # type: ignore[arg-type]
                times.append(time.perf_counter_ns() - t0)
                time.sleep(0)  # let the server's thread send (as between 1 kHz samples)
            times.sort()
            out[label] = (statistics.median(times) / 1e3, times[int(0.99 * n)] / 1e3)
        client.close()
    finally:
        server.stop()
    return out


def wait_up(endpoint: str, keys: BenchKeys, cap_s: float = 120.0) -> None:
    """Until the daq and the controller at ``endpoint`` have declared their tokens."""
    from valvebench.analysis.pipeline import Liveliness

    end = time.monotonic() + cap_s
    while True:
        try:
            session = zenoh.open(loopback_peer(connect=endpoint))
            break
        except zenoh.ZError:
            if time.monotonic() > end:
                raise
            time.sleep(0.2)
    with session:
        tokens = Liveliness(session, keys)
        while not tokens.up >= {"daq", "controller"} and time.monotonic() < end:
            tokens.wait_change(1.0)
        tokens.close()


def measure(procs: dict[str, subprocess.Popen], seconds: float
            ) -> tuple[dict[str, float], float]:
    """CPU share (% of one core) of each process over a window of ``seconds``; the window."""
    c0, t0 = {n: cpu_s(p.pid) for n, p in procs.items()}, time.monotonic()
    time.sleep(seconds)
    wall = time.monotonic() - t0
    return {n: 100 * (cpu_s(p.pid) - c0[n]) / wall for n, p in procs.items()}, wall


def show(label: str, measured: tuple[dict[str, float], float]) -> None:
    print(f" {label}:")
    for name, share in measured[0].items():
        print(f"  {name:45s} CPU {share:5.1f} % of one core")


def valvebench(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "valvebench.daq.cli", *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)


def patient_bench(folder: Path) -> Path:
    """The embedded bench config with a 1 s watchdog (its bound): on this VM the 3-period one
    trips several times a second (README), and a tripped controller stops its state stream."""
    text = (ROOT / "daq" / "default_bench.toml").read_text()
    text = text.replace("periods = 3 ", "periods = 1000 ").replace("wall_timeout_s = 0.05",
                                                                  "wall_timeout_s = 1.0")
    path = folder / "bench.toml"
    path.write_text(text)
    return path


def bench_run(seconds: float, warmup: float, folder: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    keys = BenchKeys(f"fox-bench-{os.getpid()}")
    common = ["--bench-id", keys.bench_id, "--connect", endpoint]
    daq = valvebench("controller", "--bench-id", keys.bench_id, "--listen", endpoint,
                     "--bench-config", str(patient_bench(folder)), "--with-daq", "--arm",
                     "--law", "pid", "--duration", "3600")
    procs = [daq]
    try:
        wait_up(endpoint, keys)
        fox = valvebench("foxglove", *common, "--port", "0")
        mon = valvebench("monitor", *common, "--no-screen")
        procs += [fox, mon]
        assert fox.stdout is not None
        url = fox.stdout.readline().split()[1]
        names = {"bridge (valvebench foxglove)": fox,
                 "baseline (valvebench monitor --no-screen)": mon,
                 "bench (controller --with-daq, real time)": daq}
        time.sleep(warmup)
        print(f"real-time 1 kHz bench, windows of {seconds:g} s after {warmup:g} s warm-up:")
        show("no Foxglove client", measure(names, seconds))
        client = Client(url)
        assert client.ready.wait(60), "no advertise from the bridge"
        time.sleep(warmup)
        m0, per0 = client.count, dict(client.per_topic)
        cpu, wall = measure(names, seconds)
        rate = (client.count - m0) / wall
        per = {t.rsplit("/", 2)[-2] + "/" + t.rsplit("/", 1)[-1]:
               (n - per0.get(t, 0)) / wall for t, n in client.per_topic.items()}
        client.close()
        show("one Foxglove client subscribed to every channel", (cpu, wall))
        print(f"  the client received {rate:.0f} messages/s: "
              + ", ".join(f"{t} {r:.0f}" for t, r in sorted(per.items())))
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            p.wait(30)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=20.0, help="measurement window (s)")
    p.add_argument("--warmup", type=float, default=5.0, help="wait before the window (s)")
    args = p.parse_args()
    print(machine(), flush=True)
    for label, (median, p99) in per_message_us().items():
        print(f"forward of one sample, {label}: median {median:.2f} µs, p99 {p99:.2f} µs")
    with tempfile.TemporaryDirectory() as folder:
        bench_run(args.seconds, args.warmup, Path(folder))
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
