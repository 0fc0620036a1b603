"""One bench cycle of the simulated bench, as the CAN node and the offline bench share it.

The simulated amplifier latches the newest command at the cycle boundary: by default the
command that answers sample k drives the plant during period k+1 (one period of transport
delay). With a shorter ``delay_s`` (the bench config's ``command_latency_s``: an amplifier that
applies a command on arrival) it drives the plant from t_k + delay_s to t_{k+1} + delay_s.
Real-time, lock-step and offline runs share this, so that all three give the same numbers.
"""

from __future__ import annotations

import can

from .. import frames
from ..origin import BenchOrigin
from ..wire.messages import BenchStatus, SimTruth
from .api import Plant


class BenchCycle:
    """Plant + latched amplifier command + the bench's CAN frames, cycle by cycle; ``origin``
    stamps the truth (a new one is set by the first truth: cycle 0 is now); ``delay_s``: from
    a sample to its answer driving the plant (s), 0 < delay_s ≤ period_s (None: one period)."""

    def __init__(self, plant: Plant, period_s: float, origin: BenchOrigin | None = None,
                 delay_s: float | None = None):
        self.plant, self.period_s = plant, period_s
        self.delay_s = period_s if delay_s is None else delay_s
        if not 0.0 < self.delay_s <= period_s:
            raise ValueError(f"command delay {self.delay_s!r} s is not within (0, {period_s}] s")
        self.origin = BenchOrigin() if origin is None else origin
        self.k = 0  # cycle number; the alive counter is k mod 256
        self._held = (0.0, False)  # (current A, enable) driving the plant this period
        self._latched = (0.0, False)  # newest command, applied from the next boundary
        self.answered = -1  # alive counter answered by the newest command

    def take_command(self, signals: dict[str, float]) -> None:
        """Latch a decoded ``AmplifierCommand`` frame."""
        self._latched = (float(signals["CurrentDemand"]), bool(signals["Enable"]))
        self.answered = int(signals["AnswersAlive"])

    def answered_current(self) -> bool:
        """Whether the newest command answers this cycle's sample (lock-step condition)."""
        return self.answered == self.k & 0xFF

    def advance(self) -> None:
        """Run the plant over one period: the held command for ``delay_s``, then the newest
        (which is held from then on)."""
        current, enable = self._held
        self.plant.step(current, enable, self.delay_s)
        self._held = self._latched
        if self.delay_s < self.period_s:
            self.plant.step(*self._held, self.period_s - self.delay_s)
        self.k += 1

    def frames(self) -> list[can.Message]:
        """The cycle's two frames (``BenchSpool`` first), sensor values clipped to DBC ranges."""
        m = self.plant.measure()
        status = BenchStatus.ENABLED if self._held[1] else BenchStatus(0)
        measured = (m.position_m, m.p_a_pa, m.p_b_pa, m.pilot_current_a)
        position, p_a, p_b, current = clipped = frames.clip_sensors(*measured)
        if clipped != measured:
            status |= BenchStatus.OVERRANGE
        return [frames.spool_frame(position, self.stamp_ns * 1e-9),
                frames.hydraulics_frame(p_a, p_b, current, self.k, status)]

    @property
    def stamp_ns(self) -> int:
        """Bench time of this cycle in ns, on the µs grid of the ``BenchTime`` signal."""
        return round(self.k * self.period_s * 1e6) * 1000

    def truth(self) -> SimTruth:
        """Ground truth now, as the wire message (fields matched by name with :class:`Truth`)."""
        t, stamp_ns = self.plant.truth(), self.stamp_ns
        return SimTruth(stamp_ns, self.origin.stamp(stamp_ns),
                        **{name: getattr(t, name) for name in SimTruth._fields[2:]})
