"""Process settings for the 1 kHz services (daq, controller).

CPython hands the GIL between threads every ``sys.getswitchinterval()`` (5 ms by default): a
thread that computes can hold up the bench, acquisition or zenoh callback thread for 5 ms,
i.e. five periods. 0.2 ms bounds that wait below a period.

A full (generation 2) collection walks every container object in the collector's reach. The
objects alive at start are moved out of it (``gc.freeze``) by :func:`tune_for_realtime`, but
the services create most of theirs later, when they start (numba's JIT of the simulated
bench, the DBC, zenoh declarations): ~10⁵ objects, whose full collection took ~15 ms on the
development VM, i.e. a watchdog trip. :func:`freeze_startup_heap`, called once the services
have started, freezes those too, so that collections during a run walk only what the run
itself allocated. It does not collect first: ``gc.freeze`` alone takes no time, so it may be
called while armed, and start-up leaves next to no cyclic garbage to keep (7 objects measured).
"""

from __future__ import annotations

import gc
import sys

SWITCH_INTERVAL_S = 2e-4


def tune_for_realtime() -> None:
    """At process start: the GIL switch interval; collect and freeze what is alive."""
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    gc.collect()
    gc.freeze()


def freeze_startup_heap() -> None:
    """Once the services have started: freeze every object alive (no collection, no pause)."""
    gc.freeze()
