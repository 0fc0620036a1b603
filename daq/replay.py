"""A recorded CAN log (any format python-can's :class:`can.LogReader` reads) as an input bus."""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any, Iterator

import can

from .errors import ConfigError

log = logging.getLogger(__name__)


class ReplayBus(can.BusABC):
    """Plays the frames of ``path`` back, at their recorded pace or as fast as possible.

    Frames the daq sends (commands) go nowhere; they are counted in :attr:`dropped_sends`.
    :attr:`finished` is set when the log is exhausted.
    """

    def __init__(self, path: str | Path, speed: str = "recorded", **kwargs: Any):
        if not Path(path).is_file():
            raise ConfigError(f"replay file {path}: no such file")
        try:
            self._reader = can.LogReader(path)
        except (ValueError, NotImplementedError) as err:
            raise ConfigError(f"replay file {path}: {err}") from err
        self._frames: Iterator[can.Message] = iter(self._reader)
        self._recorded = speed == "recorded"
        self._t0_wall: float | None = None
        self._t0_log = 0.0
        self.finished = False
        self.dropped_sends = 0
        self.channel_info = f"replay of {path}"
        super().__init__(channel=str(path), **kwargs)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self.finished:
            if timeout:
                time.sleep(min(timeout, 0.05))
            return None, False
        try:
            msg = next(self._frames)
        except StopIteration:
            self.finished = True
            log.info("replay finished", extra={"file": self.channel_info})
            return None, False
        except Exception as err:  # a damaged log: stop replaying, keep what was read
            self.finished = True
            log.error("replay stopped: log is damaged", extra={"error": str(err)})
            return None, False
        self._pace(msg.timestamp)
        return msg, False

    def _pace(self, stamp: float) -> None:
        if not self._recorded:
            return
        if self._t0_wall is None:
            self._t0_wall, self._t0_log = time.perf_counter(), stamp
        delay = (stamp - self._t0_log) - (time.perf_counter() - self._t0_wall)
        if delay > 0:
            time.sleep(delay)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.dropped_sends += 1

    def shutdown(self) -> None:
        stop = getattr(self._reader, "stop", None)
        if stop:
            stop()
        super().shutdown()
