"""The simulated bench as a CAN node on any python-can bus (usually the virtual one).

It sends ``BenchSpool`` + ``BenchHydraulics`` every cycle and listens for ``AmplifierCommand``
frames. Real time: cycles are paced by the wall clock. Lock-step: cycle k+1 starts only once the
command answering sample k has arrived, so results do not depend on machine load.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Callable

import can

from .. import frames
from ..errors import FrameError
from ..origin import BenchOrigin
from ..wire import dbc
from ..wire.messages import SimTruth
from .api import Plant
from .cycle import BenchCycle

log = logging.getLogger(__name__)


class SimBenchNode:
    """Runs a :class:`BenchCycle` on ``bus`` in its own thread; ``on_truth`` gets ground truth,
    stamped with ``origin`` (the daq's, which its samples are stamped with too: the first of
    the two to stamp sets it); ``delay_s``: :class:`BenchCycle`'s."""

    def __init__(self, bus: can.BusABC, plant: Plant, period_s: float, lockstep: bool = False,
                 on_truth: Callable[[SimTruth], None] | None = None,
                 origin: BenchOrigin | None = None, delay_s: float | None = None):
        self.bus, self.lockstep, self.on_truth = bus, lockstep, on_truth
        self.cycle = BenchCycle(plant, period_s, origin, delay_s)
        self.overruns = 0  # real-time cycles late by more than one period (pacing re-based)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sim-bench", daemon=True)

    def start(self) -> None:
        self._thread.start()

    @property
    def started(self) -> bool:
        return self._thread.ident is not None

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout)

    def _run(self) -> None:
        try:
            self._loop()
        except can.CanError as err:
            log.error("simulated bench stopped: bus failed", extra={"error": str(err)})

    def _loop(self) -> None:
        period = self.cycle.period_s
        t0 = time.perf_counter()
        self._send_cycle()
        while not self._stop.is_set():
            if self.lockstep:
                self._receive_until(lambda: self.cycle.answered_current(), None)
            else:
                deadline = t0 + (self.cycle.k + 1) * period
                self._receive_until(lambda: False, deadline)
                late = time.perf_counter() - deadline
                if late > period:  # a stall: resume pacing instead of sending a burst
                    self.overruns += 1
                    t0 += late
            if self._stop.is_set():
                return
            self.cycle.advance()
            self._send_cycle()

    def _receive_until(self, done: Callable[[], bool], deadline: float | None) -> None:
        """Take command frames until ``done()`` or the wall-clock ``deadline`` (or stop); at the
        deadline, also the frames already received (a thread that ran late still latches what
        came before its boundary, as an amplifier does)."""
        while not done() and not self._stop.is_set():
            timeout = 0.05 if deadline is None else deadline - time.perf_counter()
            if timeout <= 0:
                self._take_received()
                return
            msg = self.bus.recv(timeout=min(timeout, 0.05))
            if msg is not None:
                self._take(msg)

    def _take_received(self, at_most: int = 64) -> None:
        """Take up to ``at_most`` frames already waiting (a flood cannot hold the cycle up)."""
        for _ in range(at_most):
            msg = self.bus.recv(timeout=0)
            if msg is None:
                return
            self._take(msg)

    def _take(self, msg: can.Message) -> None:
        try:
            name, signals = frames.decode(msg)
        except FrameError:
            return  # not for the bench (the daq counts bad frames)
        if name == dbc.COMMAND:
            self.cycle.take_command(signals)

    def _send_cycle(self) -> None:
        if self.on_truth is not None:  # first: the truth of a cycle precedes its sample
            self.on_truth(self.cycle.truth())
        for frame in self.cycle.frames():
            self.bus.send(frame)
