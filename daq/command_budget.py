"""The daq's flood budget: at most ``command.per_sample`` commands read per bench sample.

A controller sends one command per sample; a flood (50,000 commands/s, issue 19) must cost
almost nothing. Commands of other sessions wait in a zenoh ring of ``per_sample``
(Rust, no GIL) that one command thread drains only while the budget lasts (:meth:`drain`);
beyond it the thread waits for the next sample while zenoh overwrites the oldest waiting
commands, and the ones left are read on the next sample's budget. A session-local command
(the co-located controller, handled in a callback) is counted against the same budget and
dropped beyond it before decode (:meth:`take`). The counts are not under a lock: they bound
the cost; the command gate still checks every command that is read.
"""

from __future__ import annotations

import threading
from typing import Any, Callable

import zenoh


class CommandBudget:
    """Commands since the latest sample against ``per_sample``, with the drop counts."""

    def __init__(self, per_sample: int) -> None:
        self.per_sample = per_sample
        self.dropped = 0  # taken off zenoh beyond the budget, not decoded
        self.used_up = 0  # samples after which the budget ran out
        self._since_sample = 0
        self._open = threading.Event()  # set by each sample: the command thread may read

    def on_sample(self) -> None:
        """A new bench sample: the budget is full again."""
        self._since_sample = 0
        self._open.set()

    def take(self) -> bool:
        """Count one command: True if it is within the budget (read it), else dropped."""
        if self._since_sample >= self.per_sample:
            self.dropped += 1
            return False
        self._since_sample += 1
        if self._since_sample == self.per_sample:
            self.used_up += 1
        return True

    def drain(self, ring: Any, handle: Callable[[zenoh.Sample], None],
              stop: threading.Event) -> None:
        """The command thread: ``handle`` each command off ``ring`` (a zenoh RingChannel's
        handler) while the budget lasts, else wait for the next sample; returns at ``stop``
        (with :meth:`release`) or when the ring is closed."""
        try:
            while not stop.is_set():
                if self._since_sample < self.per_sample:
                    handle(ring.recv())
                    continue
                self._open.clear()
                if self._since_sample >= self.per_sample:  # no sample since: wait for one
                    self._open.wait()
        except zenoh.ZError:  # the ring closed
            return

    def release(self) -> None:
        """Wake the command thread if it waits for a sample (the service closing)."""
        self._open.set()
