"""CAN frames → bench samples: the bus reader thread of the daq."""

from __future__ import annotations

import logging
import threading
from collections import Counter
from typing import Callable

import can

from . import frames
from .errors import FrameError
from .origin import BenchOrigin
from .wire.messages import BadFrame, BenchSample

log = logging.getLogger(__name__)


class Acquisition:
    """Reads ``bus`` in a thread; hands each sample to ``on_sample`` and each bad frame to
    ``on_bad_frame(error)``. A bad frame never stops the reader. Samples are stamped with
    ``origin`` (default: one the first sample sets)."""

    def __init__(self, bus: can.BusABC, on_sample: Callable[[BenchSample], None],
                 on_bad_frame: Callable[[FrameError], None],
                 on_frame: Callable[[can.Message], None] | None = None,
                 origin: BenchOrigin | None = None):
        self.bus = bus
        self._on_sample, self._on_bad_frame, self._on_frame = on_sample, on_bad_frame, on_frame
        self._assembler = frames.SampleAssembler(origin)
        self.frames_received = 0
        self.samples = 0
        self.bad_frames: Counter[BadFrame] = Counter()
        self.failure: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="daq-acquisition", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout)

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                msg = self.bus.recv(timeout=0.05)
                if msg is not None:
                    self.handle(msg)
                elif getattr(self.bus, "finished", False):
                    return  # a replayed log has ended
        except can.CanError as err:
            self.failure = err
            log.error("CAN bus failed; acquisition stopped", extra={"error": str(err)})

    def handle(self, msg: can.Message) -> None:
        """Process one received frame (public for the benchmark and tests)."""
        self.frames_received += 1
        if self._on_frame is not None:
            self._on_frame(msg)
        try:
            sample = self._assembler.feed(*frames.decode(msg))
        except FrameError as err:
            self.bad_frames[err.code] += 1
            self._on_bad_frame(err)
            return
        if sample is not None:
            self.samples += 1
            self._on_sample(sample)
