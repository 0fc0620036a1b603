"""``valvebench record`` as a process: SIGTERM leaves indexed files, SIGKILL loses ≤ 1 s."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh

from daq.wire import COMMAND, SAMPLE, STATE, TRUTH, BenchKeys, archive
from daq.wire.messages import AmplifierCommand, BenchSample, ControllerState, SimTruth

from ..conftest import free_port, loopback_config
from ..daq.benchsim import wait_subscribed
from .archive_check import salvage, summary_and_metadata

RATE_HZ = 1000


@pytest.fixture
def bench_session():
    """A session listening on a free loopback port: (session, endpoint)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with zenoh.open(loopback_config(listen=endpoint)) as session:
        yield session, endpoint


@pytest.fixture
def recorder(tmp_path):
    """Start ``python -m daq.cli record …`` processes; kills any left at the end."""
    procs: list[subprocess.Popen] = []

    def start(endpoint: str, bench_id: str, *extra: str) -> subprocess.Popen:
        cmd = [sys.executable, "-m", "daq.cli", "record", "--out", str(tmp_path / "out"),
               "--bench-id", bench_id, "-e", endpoint, *extra]
        procs.append(subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True,
                                      cwd=Path(__file__).parents[2]))
        return procs[-1]

    yield start
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.communicate(timeout=10)


def publish(session: zenoh.Session, keys: BenchKeys, seconds: float, full: bool) -> int:
    """Publish at 1 kHz for ``seconds`` (samples; with ``full`` also truth, state, command:
    the whole bench stream); returns the number of ticks."""
    block = zenoh.CongestionControl.BLOCK
    topics = (keys.sample, keys.truth, keys.state, keys.command) if full else (keys.sample,)
    pubs = [session.declare_publisher(k, congestion_control=block) for k in topics]
    start, n = time.monotonic(), 0
    while (t := n / RATE_HZ) < seconds:
        now = time.time_ns()
        payloads = [SAMPLE.encode(BenchSample(n, n * 10**6, now, 1e-3, 2e6, 1e6, 0.1, n & 255, 1)),
                    TRUTH.encode(SimTruth(n * 10**6, *[0.5] * 14)),
                    STATE.encode(ControllerState(n, n * 10**6, *[0.25] * 15, 3)),
                    COMMAND.encode(AmplifierCommand(n, n, now, 0.1, True))]
        for pub, payload in zip(pubs, payloads):
            pub.put(payload)
        n += 1
        if (delay := start + t - time.monotonic()) > 0:
            time.sleep(delay)
    for pub in pubs:
        pub.undeclare()
    return n


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` (Linux)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def test_sigterm_leaves_indexed_split_files_with_every_message(bench_session, recorder, tmp_path):
    session, endpoint = bench_session
    keys = BenchKeys("sigterm")
    proc = recorder(endpoint, keys.bench_id, "--split-duration", "1.0")
    wait_subscribed(session, keys.sample, timeout=20)
    session.put(keys.run, json.dumps({"law": "adaptive", "profile": "triangle"}))
    cpu0, t0 = cpu_s(proc.pid), time.monotonic()
    ticks = publish(session, keys, 3.0, full=True)
    cpu = (cpu_s(proc.pid) - cpu0) / (time.monotonic() - t0)
    print(f"recorder CPU at {4 * RATE_HZ} msg/s: {100 * cpu:.0f} % of one core")
    time.sleep(0.3)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=10) == 0
    files = sorted((tmp_path / "out").glob("sigterm_*.mcap"))
    assert len(files) >= 3
    counts = {k: 0 for k in (keys.sample, keys.truth, keys.state, keys.command)}
    for path in files:
        summary, meta, _ = summary_and_metadata(path)
        assert summary is not None and summary.chunk_indexes  # indexed
        assert meta[archive.RUN_METADATA] == [{"law": "adaptive", "profile": "triangle"}]
        for cid, n in summary.statistics.channel_message_counts.items():
            topic = summary.channels[cid].topic
            if topic in counts:
                counts[topic] += n
    assert counts == {k: ticks for k in counts}
    assert cpu < 0.5  # keeps up with CPU to spare (measured ~15–25 %)


def test_sigkill_loses_at_most_the_last_second(bench_session, recorder, tmp_path):
    session, endpoint = bench_session
    keys = BenchKeys("sigkill")
    proc = recorder(endpoint, keys.bench_id)
    wait_subscribed(session, keys.sample, timeout=20)
    ticks = publish(session, keys, 2.5, full=True)
    proc.kill()
    proc.wait(timeout=10)
    (path,) = (tmp_path / "out").glob("sigkill_*.mcap")
    messages, meta, clean = salvage(path)
    assert not clean  # no summary: the process had no chance to write it
    assert archive.RECORDER_METADATA in meta
    seqs = [SAMPLE.decode(m.data).seq for m in messages[keys.sample]]
    assert seqs == list(range(len(seqs)))  # a gap-free prefix of what was published
    lost = ticks - len(seqs)
    print(f"SIGKILL: {ticks} published, {len(seqs)} recovered, {lost} ms lost")
    assert 0 <= lost <= RATE_HZ * 1.0
