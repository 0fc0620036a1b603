"""Clean shutdown on SIGINT/SIGTERM: services set an event, commands unwind."""

from __future__ import annotations

import logging
import signal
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
