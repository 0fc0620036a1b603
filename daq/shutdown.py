"""Clean shutdown on SIGINT/SIGTERM: services set an event, commands unwind, and a service that
``valvebench run`` or ``identify`` started stops when that process dies."""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading

log = logging.getLogger("shutdown")


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in a command's main thread by :func:`unwind_on_sigterm`."""


def stop_on_signals() -> threading.Event:
    """An event set by SIGINT or SIGTERM (installed in the main thread)."""
    stop = threading.Event()

    def handler(signum, frame) -> None:
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return stop


def unwind_on_sigterm() -> None:
    """Make SIGTERM raise :class:`Terminated` in the main thread, as Ctrl-C raises
    KeyboardInterrupt, so that a command's ``finally`` blocks run: ``valvebench run`` and
    ``identify`` stop the services they started instead of leaving them running. A second
    SIGTERM while unwinding is logged and ignored, so that it cannot cut that cleanup short.
    A service replaces this with :func:`stop_on_signals`."""

    def unwinding(signum, frame) -> None:
        log.warning("SIGTERM again: already stopping")

    def handler(signum, frame) -> None:
        signal.signal(signal.SIGTERM, unwinding)
        raise Terminated("SIGTERM")

    signal.signal(signal.SIGTERM, handler)


PARENT_ENV = "VALVEBENCH_PARENT_PID"  # set for a service that must not outlive the process
PR_SET_PDEATHSIG = 1  # linux/prctl.h


def child_env() -> dict[str, str]:
    """The environment for a child service that gets SIGTERM when this process dies, even by
    SIGKILL (:func:`follow_parent`, in the child). Start it from the main thread or another
    that lives as long as the process: Linux sends the signal when the *thread* that started
    the child ends."""
    return {**os.environ, PARENT_ENV: str(os.getpid())}


def follow_parent() -> None:
    """In a child started with :func:`child_env`: have Linux send SIGTERM to this
    process when its parent dies (``prctl(PR_SET_PDEATHSIG)``), and send it now if the parent is
    already gone. The usual SIGTERM handling then stops the service cleanly (the recorder
    closes its archive, the daq disarms). Elsewhere than on Linux only the check at start-up."""
    parent = os.environ.pop(PARENT_ENV, None)
    if parent is None:
        return
    if not parent.isdigit():
        raise ValueError(f"environment variable {PARENT_ENV}={parent!r} is not a process id")
    if sys.platform.startswith("linux"):
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) != 0:
            log.warning("prctl(PR_SET_PDEATHSIG) failed: %s", os.strerror(ctypes.get_errno()))
    if os.getppid() != int(parent):
        log.warning("the process that started this service (pid %s) is gone: stopping", parent)
        os.kill(os.getpid(), signal.SIGTERM)
