"""DBC messages compiled into plain-Python packers and unpackers (the 1 kHz path).

cantools stays the reference and the only reader of ``bench.dbc``: :func:`compile_message`
reads each signal's start bit, length, byte order, signedness, scale, offset and range from a
parsed :class:`cantools.database.can.Message` and generates its ``decode`` and its two
encoders, strict and clipping (integer shifts and masks over the frame read as one integer), so
no frame layout is written anywhere by hand. The generated functions compute what cantools
computes:

* decode: the raw value, two's complement for signed signals, then ``raw * scale + offset``
  (an ``int`` for an identity conversion, as cantools returns it);
* encode: ``round((value - offset) / scale)`` exactly as cantools' conversion classes round
  (``LinearIntegerConversion`` first tries an exact ``divmod``), and :class:`OverflowError`
  for a raw value that does not fit the signal (as cantools' bitstruct raises);
* ``strict`` encode: every signal present and no other, each value within its DBC range with
  cantools' tolerance of ``|scale| × 1e-6`` (:class:`cantools.database.errors.EncodeError`
  otherwise); ``clip`` encode: each value first saturated to its DBC range (a bench's
  converters saturate), the range check then not needed.

What the generator does not handle (multiplexed or container messages, IEEE-float signals,
value tables) is not approximated: such a message gets a codec that calls cantools itself.
``tests/daq/test_framecodec.py`` checks the compiled codecs against cantools' own encode and
decode over the whole signal ranges (edges, random values, out-of-range values).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping, cast

from cantools.database.can import Message, Signal
from cantools.database.conversion import (
    IdentityConversion,
    LinearConversion,
    LinearIntegerConversion,
)
from cantools.database.errors import DecodeError, EncodeError

Values = Mapping[str, float]
Payload = bytes | bytearray  # a can.Message's data is a bytearray


@dataclass(frozen=True)
class FrameCodec:
    """One DBC message's encoder and decoder; ``compiled`` False: cantools' own, for a message
    the generator does not handle. ``source`` is the generated code (empty for cantools')."""

    message: Message
    compiled: bool
    encode_strict: Callable[[Values], bytes]
    encode_clip: Callable[[Values], bytes]
    decode: Callable[[Payload], dict[str, float]]
    source: str = ""

    def encode(self, values: Values, strict: bool = True) -> bytes:
        """The frame's payload: ``strict`` as cantools' ``encode(strict=True)``, else every
        value saturated to its DBC range first."""
        return self.encode_strict(values) if strict else self.encode_clip(values)


def compilable(message: Message) -> str | None:
    """Why ``message`` cannot be compiled (None if it can)."""
    if message.is_container or message.is_multiplexed():
        return "multiplexed or container message"
    for s in message.signals:
        conv = s.conversion
        if conv.is_float or conv.choices:
            return f"signal {s.name}: IEEE float or value table"
        if type(conv) not in (IdentityConversion, LinearIntegerConversion, LinearConversion):
            return f"signal {s.name}: conversion {type(conv).__name__}"
        if s.byte_order not in ("little_endian", "big_endian"):
            return f"signal {s.name}: byte order {s.byte_order}"
    return None


def compile_message(message: Message) -> FrameCodec:
    """The fastest codec for ``message`` that computes what cantools computes."""
    if compilable(message) is not None:
        return _cantools_codec(message)
    source = _generate(message)
    namespace: dict[str, object] = {"EncodeError": EncodeError, "DecodeError": DecodeError,
                                    "_round": round}
    exec(compile(source, f"<framecodec {message.name}>", "exec"), namespace)  # noqa: S102
    return FrameCodec(message, True, cast(Callable[[Values], bytes], namespace["encode_strict"]),
                      cast(Callable[[Values], bytes], namespace["encode_clip"]),
                      cast(Callable[[Payload], dict[str, float]], namespace["decode"]), source)


def _cantools_codec(message: Message) -> FrameCodec:
    """cantools' own encode and decode, for a message the generator does not handle."""
    def clip(values: Values) -> bytes:
        clipped = {}
        for s in message.signals:
            lo, hi = signal_range(s)
            clipped[s.name] = min(max(values[s.name], lo), hi)
        return message.encode(clipped, strict=False)

    return FrameCodec(message, False, lambda v: message.encode(dict(v), strict=True), clip,
                      lambda data: cast(dict[str, float],
                                        message.decode(bytes(data), decode_choices=False)))


def signal_range(signal: Signal) -> tuple[float, float]:
    """The DBC range of ``signal`` (physical units), unbounded on a side the DBC leaves open."""
    return (-math.inf if signal.minimum is None else signal.minimum,
            math.inf if signal.maximum is None else signal.maximum)


def _shift(signal: Signal, length_bytes: int) -> int:
    """Where ``signal``'s least significant bit sits in the frame read as one integer: little
    endian (Intel) signals in ``int.from_bytes(data, "little")``, big endian (Motorola) ones in
    ``int.from_bytes(data, "big")`` (cantools' start bit is then the MSB, sawtooth numbered)."""
    if signal.byte_order == "little_endian":
        return signal.start
    msb = 8 * (signal.start // 8) + (7 - signal.start % 8)  # network order, bit 0 = first MSB
    return 8 * length_bytes - msb - signal.length


def _generate(message: Message) -> str:
    n = message.length
    signals = message.signals
    names = [s.name for s in signals]
    dec: list[str] = []
    enc_strict: list[str] = []
    enc_clip: list[str] = []
    fits: list[str] = []
    orders = {s.byte_order for s in signals}
    if "little_endian" in orders:
        dec.append("    le = int.from_bytes(data, 'little')")
    if "big_endian" in orders:
        dec.append("    be = int.from_bytes(data, 'big')")
    out: list[str] = []
    parts: dict[str, list[str]] = {"little_endian": [], "big_endian": []}
    for i, s in enumerate(signals):
        conv = s.conversion
        shift, bits, mask = _shift(s, n), s.length, (1 << s.length) - 1
        src = "le" if s.byte_order == "little_endian" else "be"
        raw = f"(({src} >> {shift}) & {mask})" if shift else f"({src} & {mask})"
        if s.is_signed:
            dec.append(f"    r{i} = {raw}")
            dec.append(f"    if r{i} >> {bits - 1}: r{i} -= {1 << bits}")
            raw = f"r{i}"
        if isinstance(conv, IdentityConversion):
            out.append(f"{s.name!r}: {raw}")
        else:
            out.append(f"{s.name!r}: {raw} * {conv.scale!r} + {conv.offset!r}")
        lo_raw, hi_raw = ((-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if s.is_signed
                          else (0, mask))
        kind = "Signed" if s.is_signed else "Unsigned"
        to_raw = _to_raw_lines(conv, "v", f"x{i}")
        fit = [f"    if not {lo_raw} <= x{i} <= {hi_raw}:",
               f"        raise OverflowError(f'{kind} integer value {{x{i}}} out of range.')"]
        field = f"(x{i} & {mask})" if s.is_signed else f"x{i}"
        field = f"({field} << {shift})" if shift else field
        parts[s.byte_order].append(field)
        lo, hi = signal_range(s)
        tol = abs(conv.scale) * 1e-6  # cantools' tolerance, computed as cantools does
        strict = [f"    v = values[{s.name!r}]"]
        if s.minimum is not None:
            strict += [f"    if v < {s.minimum - tol!r}:",
                       f"        raise EncodeError(f'Expected signal \"{s.name}\" value greater "
                       f"than or equal to {s.minimum} in message \"{message.name}\", but got "
                       f"{{v}}.')"]
        if s.maximum is not None:
            strict += [f"    if v > {s.maximum + tol!r}:",
                       f"        raise EncodeError(f'Expected signal \"{s.name}\" value smaller "
                       f"than or equal to {s.maximum} in message \"{message.name}\", but got "
                       f"{{v}}.')"]
        clip = [f"    v = values[{s.name!r}]"]
        if s.minimum is not None:
            clip.append(f"    if v < {lo!r}: v = {lo!r}")
        if s.maximum is not None:
            clip.append(f"    if v > {hi!r}: v = {hi!r}")
        # cantools' order: each value converted then range-checked (strict), then all packed
        enc_strict += strict[:1] + to_raw + strict[1:]
        enc_clip += clip + to_raw
        fits += fit
    tail = []
    le, be = parts["little_endian"], parts["big_endian"]
    if le and be:
        tail.append(f"    return ({' | '.join(be)} | int.from_bytes(({' | '.join(le)})"
                    f".to_bytes({n}, 'little'), 'big')).to_bytes({n}, 'big')")
    elif be:
        tail.append(f"    return ({' | '.join(be)}).to_bytes({n}, 'big')")
    else:
        tail.append(f"    return ({' | '.join(le) or '0'}).to_bytes({n}, 'little')")
    known = "{" + ", ".join(repr(x) for x in names) + "}"
    lines = [f"# {message.name}: generated from the DBC by daq.wire.framecodec",
             "def decode(data):",
             f"    if len(data) != {n}:",
             f"        raise DecodeError(f'Wrong data size: {{len(data)}} instead of {n} bytes')",
             *dec,
             "    return {" + ", ".join(out) + "}",
             "",
             f"_KNOWN = frozenset({known})" if names else "_KNOWN = frozenset()",
             "def encode_strict(values):",
             "    if values.keys() != _KNOWN:",
             "        unknown = set(values) - _KNOWN",
             "        if unknown:",
             "            raise EncodeError('The following signals were specified but are not '",
             "                              f'required to encode the message:{unknown}')",
             "        missing = min(_KNOWN - set(values))",
             "        raise EncodeError(f'The signal \"{missing}\" is required for encoding.')",
             *enc_strict, *fits, *tail,
             "",
             "def encode_clip(values):",
             *enc_clip, *fits, *tail, ""]
    return "\n".join(lines)


def _to_raw_lines(conv: object, value: str, raw: str) -> list[str]:
    """``raw = value`` converted to the signal's raw integer, as cantools' conversion does."""
    if isinstance(conv, IdentityConversion):
        return [f"    {raw} = _round({value})"]
    if isinstance(conv, LinearIntegerConversion):  # cantools: an exact divmod first
        return [f"    q, rem = divmod({value} - {conv.offset!r}, {conv.scale!r})",
                f"    {raw} = _round(q if rem == 0 else ({value} - {conv.offset!r}) / "
                f"{conv.scale!r})"]
    assert isinstance(conv, LinearConversion)
    return [f"    {raw} = _round(({value} - {conv.offset!r}) / {conv.scale!r})"]
