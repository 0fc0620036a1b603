"""One clock per run: the ``log_time`` of every message in an archive.

A message with a bench time stamp (``stamp_ns``: samples, controller states, the simulated
bench's truth) is logged at ``origin_ns + stamp_ns``; any other message (commands, events,
JSON) at the bench's *now*, the origin plus the latest stamp seen. The origin is the run's
wall-clock start: given for an offline run (the time it was started); for a live recording
the daq's, which its messages carry (``stamp`` − ``stamp_ns`` of the first stamped message:
the daq sets it when its bench clock starts, :mod:`valvebench.daq.origin`), so each stamped
message is logged at its own ``stamp``; for messages of an older wire version, which have no
``stamp``, the receive time of the first stamped message minus its stamp. A lock-step archive
is so not stretched by the wall time its lock-step took, and a real-time one lies within the
latency of the wall clock. Before the first stamped message, messages are logged at their
receive time.

A stamp more than :data:`RESTART_S` behind the latest one means the bench's clock started
again (a daq restart): the origin is taken again, the new daq's (or from the arrival), but
never so that time goes back before the last log time. A new origin that comes without such a
jump (a daq restarted while a real bench's clock ran on: the same origin within the
transport latency) is not taken: the run keeps its clock.
"""

from __future__ import annotations

from typing import Any

from ..wire import Time

RESTART_S = 1.0  # a stamp this far behind the latest: the bench clock was restarted


def bench_times(msg: Any) -> tuple[int | None, int | None]:
    """(``stamp_ns``, ``stamp`` in ns since the epoch) of a decoded message, each None where it
    has none (``stamp``: a message of an older wire version, or one without a bench time)."""
    stamp = getattr(msg, "stamp", None)
    return getattr(msg, "stamp_ns", None), stamp.ns if isinstance(stamp, Time) else None


class RunClock:
    """Log times (ns since the epoch) for one run's messages."""

    def __init__(self, origin_ns: int | None = None):
        self.origin_ns = origin_ns  # wall-clock time of bench time 0, once known
        self._latest_ns: int | None = None  # the latest bench stamp seen
        self._last_log_ns = 0

    def stamped(self, stamp_ns: int, received_ns: int, wall_ns: int | None = None) -> int:
        """The log time of a message with bench time ``stamp_ns`` and, if it carries one, its
        wall-clock time ``wall_ns`` (its ``stamp``), that arrived at ``received_ns``; both
        decide the origin only while it is not known, or when the bench restarted."""
        restarted = (self._latest_ns is not None
                     and stamp_ns < self._latest_ns - RESTART_S * 1e9)
        if self.origin_ns is None or restarted:
            origin = (received_ns if wall_ns is None else wall_ns) - stamp_ns
            if restarted or wall_ns is None:  # time goes on from the last log time
                origin = max(origin, self._last_log_ns - stamp_ns)
            self.origin_ns = origin
        if self._latest_ns is None or stamp_ns > self._latest_ns or restarted:
            self._latest_ns = stamp_ns
        return self._logged(self.origin_ns + stamp_ns)

    def unstamped(self, received_ns: int) -> int:
        """The log time of a message without a bench time of its own: the bench's now."""
        if self.origin_ns is None or self._latest_ns is None:
            return self._logged(received_ns)
        return self._logged(self.origin_ns + self._latest_ns)

    def _logged(self, log_ns: int) -> int:
        self._last_log_ns = max(self._last_log_ns, log_ns)
        return log_ns
