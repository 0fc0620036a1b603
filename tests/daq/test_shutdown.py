"""follow_parent at a service's start: a bad parent pid is named, an orphan stops at once (the
SIGKILL case itself: tests/integration/test_sigterm.py)."""

from __future__ import annotations

import os
import subprocess
import sys

from valvebench.daq.shutdown import PARENT_ENV


def status_with_parent(parent: str) -> subprocess.CompletedProcess:
    """``valvebench bench status`` started as a service of ``parent``."""
    return subprocess.run([sys.executable, "-m", "valvebench.daq.cli", "bench", "status"],
                          env={**os.environ, PARENT_ENV: parent}, capture_output=True,
                          text=True, timeout=120)


def test_a_parent_pid_that_is_not_a_number_is_named() -> None:
    done = status_with_parent("bench0")
    assert done.returncode == 2
    assert f"{PARENT_ENV}='bench0' is not a process id" in done.stderr


def test_a_service_whose_parent_is_already_gone_stops_before_it_starts() -> None:
    done = status_with_parent("2" if os.getpid() == 1 else "1")  # its parent is this process
    assert done.returncode == 143, done.stderr
    assert "is gone: stopping" in done.stderr and "stopped by SIGTERM" in done.stderr
