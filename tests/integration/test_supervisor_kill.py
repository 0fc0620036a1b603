"""A supervisor killed outright (SIGKILL: no handler runs) takes the controller it started with
it: the controller is started from one long-lived thread, so Linux's parent-death signal
reaches it when the supervisor dies and not when the request that started it ends."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import pytest
import zenoh

from valvebench.analysis.pipeline import Liveliness
from valvebench.daq.bench_cli import query
from valvebench.daq.wire import BenchKeys
from valvebench.daq.zconf import free_loopback_port, loopback_peer

from tests.integration.test_sigterm import READY_CAP_S, alive, process, wait_gone


def valvebench(*args: str, logs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "valvebench.daq.cli", *args],
                            stdout=logs, stderr=subprocess.STDOUT)


def wait_token(session: zenoh.Session, name: str, procs: list[subprocess.Popen]) -> None:
    """Until service ``name``'s liveliness token is up (a cap for a busy machine, not a guess)."""
    tokens = Liveliness(session, BenchKeys())
    try:
        deadline = time.monotonic() + READY_CAP_S
        while name not in tokens.up:
            assert all(p.poll() is None for p in procs), "a service ended at start"
            assert time.monotonic() < deadline, f"no {name} token after {READY_CAP_S:g} s"
            tokens.wait_change(0.5)
    finally:
        tokens.close()


def wait_state(session: zenoh.Session, keys: BenchKeys, procs: list[subprocess.Popen],
               controller: dict[int, int]) -> None:
    """Until the controller's first state arrives: it runs after its start request ended
    (with the request's thread as its parent thread it got SIGTERM there)."""
    got = threading.Event()
    with session.declare_subscriber(keys.state, lambda _: got.set()):
        deadline = time.monotonic() + READY_CAP_S
        while not got.wait(0.05):
            assert all(p.poll() is None for p in procs), "a service ended"
            assert alive(controller), "the controller ended before its first state"
            assert time.monotonic() < deadline, f"no controller state after {READY_CAP_S:g} s"


@pytest.mark.timeout(900)
def test_a_killed_supervisor_takes_its_controller_with_it(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    keys = BenchKeys()
    controller: dict[int, int] = {}
    with (tmp_path / "services.log").open("w") as logs:
        # lock-step: a realtime daq's 3-period watchdog may trip at the arm on a busy machine
        # (the controller's first answer late), which is the realtime promise, not this test's
        procs = [valvebench("daq", "--listen", endpoint, "--sim-mode", "lockstep", logs=logs)]
        procs.append(valvebench("supervisor", "--connect", endpoint, "--archive",
                                str(tmp_path / "archive"), "--logs", str(tmp_path / "logs"),
                                logs=logs))
        try:
            with zenoh.open(loopback_peer(connect=endpoint)) as session:
                wait_token(session, "supervisor", procs)
                answer = query(session, keys.run_start, {"law": "pid", "duration_s": 3600},
                               timeout_s=READY_CAP_S)
                assert answer["state"] == "running", answer
                pid = answer["run"]["pid"]
                controller = {pid: process(pid)[1]}
                wait_state(session, keys, procs, controller)  # it outlives the request that started it
                assert alive(controller) == [pid]
                procs[1].send_signal(signal.SIGKILL)
                procs[1].wait(60)
                wait_gone(controller)
        finally:
            for pid in alive(controller):
                os.kill(pid, signal.SIGKILL)
            for p in procs:
                if p.poll() is None:
                    p.terminate()
                    p.wait(60)
