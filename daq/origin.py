"""The wall-clock origin of a bench clock: the time (ns since the epoch) of bench time 0.

The daq owns one per bench clock and stamps every message that has a bench time with it
(``stamp`` = origin + ``stamp_ns``, :class:`~valvebench.daq.wire.Time`): the samples it
assembles and the simulated bench's truth; the controller copies the answered sample's stamp.
So the run's one clock (docs/recorder.md) is defined where the bench time is, and the
recorder reads it off the messages. The origin is set by whoever sees the clock start first:
given (an offline run: the time it started), the simulated bench when it sends its cycle 0,
or the first sample of a real bench (its arrival minus its bench time).
"""

from __future__ import annotations

import threading
import time
from typing import Callable

from .wire import Time


class BenchOrigin:
    """The origin of one bench clock, set once (thread-safe: the simulated bench's thread and
    the acquisition thread share one)."""

    def __init__(self, origin_ns: int | None = None,
                 clock: Callable[[], int] = time.time_ns):
        """``origin_ns``: known already (an offline run); else the first :meth:`stamp` sets it
        from ``clock`` (ns since the epoch)."""
        self._ns, self._clock, self._lock = origin_ns, clock, threading.Lock()

    @property
    def ns(self) -> int | None:
        """The origin (ns since the epoch), once known."""
        return self._ns

    def stamp(self, stamp_ns: int, now_ns: int | None = None) -> Time:
        """The wall-clock time of bench time ``stamp_ns``. The first call, if the origin is not
        known yet, sets it to ``now_ns`` (default: the clock's now) − ``stamp_ns``: bench time
        ``stamp_ns`` is now."""
        origin = self._ns
        if origin is None:
            with self._lock:
                if self._ns is None:
                    self._ns = (self._clock() if now_ns is None else now_ns) - stamp_ns
                origin = self._ns
        return Time.of_ns(origin + stamp_ns)
