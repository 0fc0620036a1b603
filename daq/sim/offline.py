"""The simulated bench and the daq's command path in one process: no CAN bus, no zenoh.

The controller's offline mode steps this. It runs the very code of a lock-step run, the same
frames through the same DBC, the same sample assembly and the same :class:`CommandGate`
(validation, clamping, watchdog), so offline and lock-step runs give the same numbers.
"""

from __future__ import annotations

from .. import frames
from ..actuation import CommandGate, Output
from ..config import BenchConfig
from ..origin import BenchOrigin
from ..wire.messages import AmplifierCommand, BenchSample, RejectReason, SimTruth
from .api import Plant
from .cycle import BenchCycle


class OfflineBench:
    """A lock-step bench stepped by the caller: read :attr:`sample`, answer with
    :meth:`command`, repeat. The gate is armed from the start; :attr:`trip` says why it
    tripped, if it did (the bench then runs on the safe command, as a tripped daq). ``origin_ns``:
    the wall-clock time of bench time 0 the messages are stamped with (default: now)."""

    def __init__(self, plant: Plant, cfg: BenchConfig, origin_ns: int | None = None):
        self.origin = BenchOrigin(origin_ns)
        self.cycle = BenchCycle(plant, cfg.period_s, self.origin, cfg.command_delay_s)
        self.gate = CommandGate(cfg.command, cfg.watchdog, cfg.period_s)
        self._assembler = frames.SampleAssembler(self.origin)
        self._counter = 0
        self.trip: str | None = None
        self.gate.arm(0.0)  # as a lock-step daq: armed first, then the bench starts
        self.sample = self._read()
        self.gate.on_sample(self.sample.seq, 0.0)

    def truth(self) -> SimTruth:
        """Ground truth at the current sample."""
        return self.cycle.truth()

    def command(self, cmd: AmplifierCommand) -> Output | RejectReason:
        """Answer the current sample and advance one period; returns what the gate made of it."""
        result = self.gate.on_command(cmd, 0.0)
        out = result if isinstance(result, Output) else self.gate.safe_output()
        frame = frames.command_frame(out.current_a, out.enable, self._counter, out.sample_seq)
        self._counter = (self._counter + 1) & 0xFF
        self.cycle.take_command(frames.decode(frame)[1])
        self.cycle.advance()
        self.sample = self._read()
        if self.gate.on_sample(self.sample.seq, 0.0) is not None:  # the watchdog, as in the daq
            self.trip = (f"sample {self.sample.seq} ({self.sample.seq * self.gate.period_s:.3f} s): "
                         f"{self.gate.trip_reason}")
        return result

    def _read(self) -> BenchSample:
        sample = None
        for frame in self.cycle.frames():
            sample = self._assembler.feed(*frames.decode(frame))
        assert sample is not None
        return sample
