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

import ctypes
import gc
import logging
import os
import sys

from .config import RealtimeConfig
from .errors import RealtimeError

log = logging.getLogger(__name__)

SWITCH_INTERVAL_S = 2e-4
_MCL_CURRENT, _MCL_FUTURE = 1, 2  # <sys/mman.h> on Linux


def tune_for_realtime(rt: RealtimeConfig = RealtimeConfig()) -> None:
    """At process start, before any service thread: the GIL switch interval; collect and
    freeze what is alive; then the opt-in ``[realtime]`` settings (:class:`RealtimeError` if
    the OS refuses one: asked for, they are not silently left out)."""
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    gc.collect()
    gc.freeze()
    apply_settings(rt)


def apply_settings(rt: RealtimeConfig) -> None:
    """CPU affinity, locked memory and SCHED_FIFO for this thread and the threads it starts."""
    try:
        if rt.cpus:
            os.sched_setaffinity(0, rt.cpus)
        if rt.lock_memory:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
                raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()))
        if rt.priority:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt.priority))
    except (OSError, AttributeError) as err:
        raise RealtimeError(
            f"[realtime] {rt}: {err} (priority needs CAP_SYS_NICE or systemd LimitRTPRIO >= "
            "the priority; lock_memory needs CAP_IPC_LOCK or LimitMEMLOCK=infinity; cpus must "
            f"exist: this machine has {os.cpu_count()})") from err
    if rt != RealtimeConfig():
        log.info("real-time settings applied", extra={"priority": rt.priority,
                                                      "cpus": rt.cpus,
                                                      "lock_memory": rt.lock_memory})


def fifo_priority() -> int:
    """The calling thread's SCHED_FIFO priority; 0 under any other policy."""
    try:
        if os.sched_getscheduler(0) == os.SCHED_FIFO:
            return os.sched_getparam(0).sched_priority
    except (OSError, AttributeError):
        pass
    return 0


def freeze_startup_heap() -> None:
    """Once the services have started: freeze every object alive (no collection, no pause)."""
    gc.freeze()
