"""SIGTERM to ``valvebench run`` stops the four services it started (it used to leave them
running: the default SIGTERM ended the parent without unwinding); SIGKILL, which no process
can handle, stops them too (Linux's parent-death signal); and what was recorded stays readable
by the official mcap reader."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh
from mcap.reader import make_reader

from valvebench.daq.wire import BenchKeys
from valvebench.daq.zconf import loopback_peer

SERVICES = 4  # daq, recorder, live analysis, controller
READY_CAP_S = 600.0  # a cap for a busy machine; the test goes on as soon as the run records


def process(pid: int) -> tuple[int, int] | None:
    """(parent pid, start time in clock ticks) of ``pid``, or None once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return int(fields[1]), int(fields[19])


def children_of(parent: int) -> dict[int, int]:
    """pid -> start time of the processes whose parent is ``parent``."""
    kids = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (info := process(int(entry.name))) and info[0] == parent:
            kids[int(entry.name)] = info[1]
    return kids


def alive(kids: dict[int, int]) -> list[int]:
    """The pids of ``kids`` still running (a reused pid has another start time)."""
    return [pid for pid, start in kids.items() if (info := process(pid)) and info[1] == start]


def daq_endpoint(kids: dict[int, int]) -> str | None:
    """The endpoint the run's daq listens on (from its command line), once it is running."""
    for pid in kids:
        try:
            argv = Path(f"/proc/{pid}/cmdline").read_bytes().decode().split("\0")
        except OSError:
            continue
        if "daq" in argv and "--listen" in argv:
            return argv[argv.index("--listen") + 1]
    return None


def wait_until_sampling(proc: subprocess.Popen) -> dict[int, int]:
    """Poll until the run has its four services, then until a sample of the bench reaches an
    outside zenoh session connected to its daq: the run is recording."""
    deadline = time.monotonic() + READY_CAP_S
    while len(kids := children_of(proc.pid)) < SERVICES or not (endpoint := daq_endpoint(kids)):
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        assert time.monotonic() < deadline, f"not started after {READY_CAP_S:g} s: {kids}"
        time.sleep(0.05)
    sampled = threading.Event()
    with zenoh.open(loopback_peer(connect=endpoint)) as session:
        with session.declare_subscriber(BenchKeys().sample, lambda _: sampled.set()):
            while not sampled.wait(0.05):
                assert proc.poll() is None, proc.communicate()[1][-2000:]
                assert time.monotonic() < deadline, f"no sample after {READY_CAP_S:g} s"
    return kids


def assert_archive_closed(folder: Path) -> None:
    """The run's one archive has its summary (the recorder closed it) and samples."""
    (path,) = folder.glob("*/pid/*.mcap")
    with path.open("rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None
        samples = sum(1 for _ in reader.iter_messages(topics=[BenchKeys().sample]))
    assert samples > 0


def wait_gone(kids: dict[int, int]) -> None:
    """Poll until none of ``kids`` runs (a cap for a busy machine, not a guess)."""
    deadline = time.monotonic() + 120.0
    while alive(kids):
        assert time.monotonic() < deadline, f"still running: {alive(kids)}"
        time.sleep(0.05)


@pytest.mark.timeout(900)
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_a_killed_run_stops_its_services_and_keeps_the_archive(tmp_path, signum):
    proc = subprocess.Popen([sys.executable, "-m", "valvebench.daq.cli", "run", "--laws", "pid",
                             "--duration", "3600", "--out", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    kids: dict[int, int] = {}
    try:
        kids = wait_until_sampling(proc)
        proc.send_signal(signum)
        _, stderr = proc.communicate(timeout=120)
        if signum == signal.SIGTERM:  # the parent stops its services before it exits
            assert proc.returncode == 143, stderr[-2000:]
            assert "stopped by SIGTERM" in stderr
            assert alive(kids) == []
        else:  # the parent is gone at once; its services follow it
            assert proc.returncode == -signal.SIGKILL
            wait_gone(kids)
        assert_archive_closed(tmp_path)
    finally:
        for pid in alive(kids):
            os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
