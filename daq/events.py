"""Bench events on zenoh, rate-limited per (kind, code) so that a flood cannot swamp the link."""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from typing import Callable

from .wire.messages import BenchEvent, EventKind

log = logging.getLogger(__name__)

#: kinds published every time; the others at most once per ``min_interval_s`` per code
ALWAYS = {EventKind.SERVICE_START, EventKind.SERVICE_STOP, EventKind.RUN_START,
          EventKind.RUN_STOP, EventKind.ARMED, EventKind.WATCHDOG_TRIP, EventKind.BENCH_FAULT}


class EventSink:
    """Counts every event; hands the ones worth publishing to ``publish``."""

    def __init__(self, publish: Callable[[BenchEvent], None], min_interval_s: float = 1.0):
        self._publish = publish
        self._min_interval_s = min_interval_s
        self._last: dict[tuple[int, int], float] = {}
        self._lock = threading.Lock()
        self.counts: Counter[tuple[int, int]] = Counter()

    def emit(self, kind: EventKind, code: int = 0, detail: str = "", sample_seq: int = 0,
             value: float = 0.0) -> None:
        now = time.monotonic()
        with self._lock:
            self.counts[(kind, code)] += 1
            count = self.counts[(kind, code)]
            due = kind in ALWAYS or now - self._last.get((kind, code), -1e9) >= self._min_interval_s
            if due:
                self._last[(kind, code)] = now
        if not due:
            return
        level = logging.WARNING if kind not in ALWAYS or kind == EventKind.WATCHDOG_TRIP \
            else logging.INFO
        log.log(level, "event %s", kind.name, extra={"code": code, "count": count,
                                                     "detail": detail, "sample_seq": sample_seq})
        self._publish(BenchEvent(time.time_ns(), max(sample_seq, 0), count, value, int(kind),
                                 int(code), detail))
