"""CAN frames ⇄ values, through the bench DBC only (no bit packing anywhere else).

The packing is the DBC's, compiled once at import by :mod:`valvebench.daq.wire.framecodec` from the
messages cantools parsed; cantools' own encode/decode, the reference the tests compare with,
cost several times as much per frame (``bench/cycle_cost.py``), three frames a 1 kHz cycle.

Bench → daq: every cycle the bench sends ``BenchSpool`` then ``BenchHydraulics``; the second
closes the cycle. :class:`SampleAssembler` turns the pair into one :class:`BenchSample`,
numbering samples by the unwrapped alive counter (a lost cycle is a gap in ``seq``) and stamping
them with the unwrapped bench clock (``stamp_ns``) and that time on the wall clock (``stamp``:
the frames carry no wall time; :class:`~valvebench.daq.origin.BenchOrigin` adds it).
"""

from __future__ import annotations

import time

import can

from .errors import FrameError
from .origin import BenchOrigin
from .wire import dbc
from .wire.framecodec import FrameCodec, compile_message, signal_range
from .wire.messages import BadFrame, BenchSample, BenchStatus

_DB = dbc.bench_database()
SPOOL = _DB.get_message_by_name(dbc.SPOOL)
HYDRAULICS = _DB.get_message_by_name(dbc.HYDRAULICS)
COMMAND = _DB.get_message_by_name(dbc.COMMAND)
CODECS: dict[str, FrameCodec] = {m.name: compile_message(m) for m in _DB.messages}
_SPOOL, _HYDRAULICS, _COMMAND = CODECS[dbc.SPOOL], CODECS[dbc.HYDRAULICS], CODECS[dbc.COMMAND]
_BY_ID = {m.frame_id: CODECS[m.name] for m in _DB.messages}
_BENCH_TIME_WRAP_NS = 2**32 * 1000  # BenchTime counts µs in 32 bits
_STATUS_BITS = (("StatusEnabled", BenchStatus.ENABLED), ("StatusFault", BenchStatus.FAULT),
                ("StatusOverrange", BenchStatus.OVERRANGE))
_STATUS_MASKS = tuple((name, int(bit)) for name, bit in _STATUS_BITS)  # int &: no Flag objects
_RANGE = {s.name: signal_range(s) for m in (SPOOL, HYDRAULICS) for s in m.signals}


def decode(msg: can.Message) -> tuple[str, dict[str, float]]:
    """``(message name, signals)`` of a frame; :class:`FrameError` says what is wrong with it."""
    if msg.is_error_frame or msg.is_remote_frame:
        raise FrameError(BadFrame.UNDECODABLE, f"{'error' if msg.is_error_frame else 'remote'} "
                         f"frame id 0x{msg.arbitration_id:x}")
    codec = _BY_ID.get(msg.arbitration_id)
    if codec is None or msg.is_extended_id != codec.message.is_extended_frame:
        raise FrameError(BadFrame.UNKNOWN_ID, f"unknown frame id 0x{msg.arbitration_id:x}")
    spec = codec.message
    if len(msg.data) != spec.length:
        raise FrameError(BadFrame.WRONG_LENGTH, f"{spec.name}: {len(msg.data)} bytes, "
                         f"expected {spec.length}")
    try:
        signals = codec.decode(msg.data)
    except Exception as err:  # a codec left to cantools raises several types for bad payloads
        raise FrameError(BadFrame.UNDECODABLE, f"{spec.name}: {err}") from err
    return spec.name, signals


def _frame(codec: FrameCodec, values: dict[str, float], strict: bool = True) -> can.Message:
    """The frame of ``codec``'s message: ``strict``, values outside the DBC range refused
    (``EncodeError``); else clipped to it first (a bench's converters saturate)."""
    spec = codec.message
    return can.Message(arbitration_id=spec.frame_id, data=codec.encode(values, strict),
                       is_extended_id=spec.is_extended_frame)


def _clip(signal: str, value: float) -> float:
    """``value`` within the DBC range of ``signal``."""
    lo, hi = _RANGE[signal]
    return min(max(value, lo), hi)


def clip_sensors(position_m: float, p_a_pa: float, p_b_pa: float,
                 pilot_current_a: float) -> tuple[float, float, float, float]:
    """The bench's sensor values clipped to their DBC ranges (m, Pa, Pa, A), as its converters
    saturate."""
    return (_clip("SpoolPosition", position_m), _clip("PressureA", p_a_pa),
            _clip("PressureB", p_b_pa), _clip("PilotCurrent", pilot_current_a))


def command_frame(current_a: float, enable: bool, counter: int, answers_alive: int) -> can.Message:
    """The ``AmplifierCommand`` frame (current in A)."""
    return _frame(_COMMAND, {"CurrentDemand": current_a, "Enable": int(enable),
                             "CommandCounter": counter & 0xFF,
                             "AnswersAlive": answers_alive & 0xFF})


def spool_frame(position_m: float, bench_time_s: float) -> can.Message:
    """The ``BenchSpool`` frame; the bench clock wraps in the frame as on a real bench."""
    wrapped = (bench_time_s * 1e6) % 2**32 / 1e6
    return _frame(_SPOOL, {"SpoolPosition": position_m, "BenchTime": wrapped}, strict=False)


def hydraulics_frame(p_a_pa: float, p_b_pa: float, pilot_current_a: float, alive: int,
                     status: BenchStatus) -> can.Message:
    """The ``BenchHydraulics`` frame (pressures in Pa, current in A)."""
    values = {"PressureA": p_a_pa, "PressureB": p_b_pa, "PilotCurrent": pilot_current_a,
              "AliveCounter": alive & 0xFF}
    bits = int(status)
    for name, mask in _STATUS_MASKS:
        values[name] = 1 if bits & mask else 0
    return _frame(_HYDRAULICS, values, strict=False)


class SampleAssembler:
    """Pairs the two bench frames of a cycle into a :class:`BenchSample`, stamped with the
    wall-clock ``origin`` of the bench clock (the frames carry bench time only; a new one is
    set by the first sample)."""

    def __init__(self, origin: BenchOrigin | None = None) -> None:
        self.origin = BenchOrigin() if origin is None else origin
        self._spool: dict[str, float] | None = None
        self._seq = -1
        self._stamp_ns = -1

    def feed(self, name: str, signals: dict[str, float]) -> BenchSample | None:
        """Take one decoded bench frame; return the sample when it closes a cycle."""
        if name == dbc.SPOOL:
            self._spool = signals
            return None
        if name != dbc.HYDRAULICS:
            return None
        spool, self._spool = self._spool, None
        if spool is None:
            raise FrameError(BadFrame.INCOMPLETE_CYCLE, "BenchHydraulics without BenchSpool")
        if self._seq >= 0 and int(signals["AliveCounter"]) == self._seq & 0xFF:
            raise FrameError(BadFrame.ALIVE_STUCK, f"alive counter stuck at {self._seq & 0xFF}")
        self._seq = self._unwrap(self._seq, int(signals["AliveCounter"]), 256)
        self._stamp_ns = self._unwrap(self._stamp_ns, round(spool["BenchTime"] * 1e9),
                                      _BENCH_TIME_WRAP_NS)
        status = 0
        for bit_name, bit in _STATUS_BITS:
            status |= bit if signals[bit_name] else 0
        host_ns = time.time_ns()
        return BenchSample(self._seq, self._stamp_ns, self.origin.stamp(self._stamp_ns, host_ns),
                           host_ns, float(spool["SpoolPosition"]), float(signals["PressureA"]),
                           float(signals["PressureB"]), float(signals["PilotCurrent"]),
                           int(signals["AliveCounter"]), int(status))

    @staticmethod
    def _unwrap(previous: int, wrapped: int, modulus: int) -> int:
        """The smallest value > ``previous`` congruent to ``wrapped`` (first call: ``wrapped``)."""
        if previous < 0:
            return wrapped
        step = (wrapped - previous) % modulus
        return previous + (step if step else modulus)
