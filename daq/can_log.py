"""The daq's raw CAN log (``--can-log FILE.blf|.asc|.log|…``): python-can's own writers, made
safe for any channel name, and never a reason for acquisition to stop.

python-can's BLF writer stores ``channel2int(msg.channel) + 1`` in 16 bits, and
``channel2int`` takes the trailing digits of a channel *name*: a virtual bus called
``test-ab123456`` became channel 123457 and the writer raised ``struct.error`` inside the
acquisition thread, which then stopped. Frames whose channel number does not fit are logged
without a channel (the writer's default). A write that fails anyway is reported once, by file
and error, and logging stops; acquisition goes on.
"""

from __future__ import annotations

import copy
import logging
import struct
import threading

import can
from can.util import channel2int

log = logging.getLogger(__name__)

MAX_CHANNEL = 0xFFFE  # BLF: channel + 1 in an unsigned 16-bit field


class CanLog:
    """A raw CAN log file; ``write`` may be called from several threads."""

    def __init__(self, path: str) -> None:
        self.path = path
        self._writer = can.Logger(path)
        self._lock = threading.Lock()
        self.failed: str | None = None  # why logging stopped, if it did

    def write(self, msg: can.Message) -> None:
        """Append one frame (received or sent)."""
        with self._lock:
            if self.failed is not None:
                return
            try:
                self._writer.on_message_received(loggable(msg))
            except (struct.error, ValueError, OSError) as err:
                self.failed = f"{self.path}: {err}"
                log.error("CAN log stopped; acquisition goes on",
                          extra={"file": self.path, "error": str(err)})

    def stop(self) -> None:
        """Flush and close the file."""
        with self._lock:
            self._writer.stop()


def loggable(msg: can.Message) -> can.Message:
    """``msg``, or a copy without its channel when the channel's number does not fit."""
    number = channel2int(msg.channel)
    if number is None or 0 <= number < MAX_CHANNEL:
        return msg
    out = copy.copy(msg)
    out.channel = None
    return out
