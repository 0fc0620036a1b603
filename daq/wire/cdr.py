"""A codec for flat messages in ROS 2 CDR (little endian, XCDR1), derived from the message class.

Each message is a :class:`typing.NamedTuple` whose fields are annotated with one of the
primitive aliases below. From that single definition this module derives

* the ``ros2msg`` schema text that is registered in MCAP files (Foxglove and the official
  ``mcap-ros2-support`` decoder read it), with the members of a field's enum class as
  constants so that viewers can name its values, and
* a precompiled :class:`struct.Struct` in CDR layout: the 4-byte encapsulation header, then
  each primitive aligned to its own size relative to the end of the header.

The wire format starts every message with a ``uint8 version`` field that the Python tuple does
not carry: the codec writes its own version and refuses payloads of another one.

Decoding accepts what other DDS stacks send (XTypes 1.3, 7.6.3.1.2): encapsulation options
whose two low bits give a padding count (eProsima Fast CDR sets them), and up to
:data:`MAX_PADDING` zero bytes after the last field that bring the payload to a multiple of
4 bytes (RTPS pads serialized data so). Anything else after the last field is refused.

Messages are flat: primitives, fields of a fixed nested type of :data:`NESTED` (ROS 2's
``builtin_interfaces/Time``, :class:`Time`: its members inline, as CDR lays out a nested
struct, and its definition appended to the schema as rosbag2 writes one), plus at most one
``string`` as the last field. That keeps encode + decode of a sample to one ``struct`` call each.
"""

from __future__ import annotations

import enum
import struct
import typing
from typing import Annotated, Any, Generic, NamedTuple, TypeVar

Bool = Annotated[bool, "bool"]
U8 = Annotated[int, "uint8"]
U16 = Annotated[int, "uint16"]
U32 = Annotated[int, "uint32"]
U64 = Annotated[int, "uint64"]
I32 = Annotated[int, "int32"]
I64 = Annotated[int, "int64"]
F64 = Annotated[float, "float64"]
Str = Annotated[str, "string"]

#: ROS 2 primitive -> (struct code, size in bytes)
_PRIMITIVES = {
    "bool": ("?", 1),
    "uint8": ("B", 1),
    "uint16": ("H", 2),
    "uint32": ("I", 4),
    "uint64": ("Q", 8),
    "int32": ("i", 4),
    "int64": ("q", 8),
    "float64": ("d", 8),
}
CDR_LE_HEADER = b"\x00\x01\x00\x00"  # representation CDR_LE, options 0 (what encode writes)
CDR_LE = CDR_LE_HEADER[:2]  # the representation identifier decode requires
MAX_PADDING = 3  # zero bytes decode accepts after the last field, to a 4-byte boundary
MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"

M = TypeVar("M", bound=NamedTuple)
ZENOH_CDR = "application/cdr"  # zenoh encoding of the CDR messages (with the schema name)
ZENOH_JSON = "application/json"  # zenoh encoding of the JSON payloads (status, run, metrics)


class CodecError(ValueError):
    """A payload that does not decode as the expected message."""


NS_PER_S = 1_000_000_000


class Time(NamedTuple):
    """ROS 2's ``builtin_interfaces/Time``: ``sec`` (s) + ``nanosec`` (ns, < 10⁹) since the
    Unix epoch."""

    sec: I32
    nanosec: U32

    @classmethod
    def of_ns(cls, ns: int) -> "Time":
        """The Time of ``ns`` since the epoch; ``ValueError`` where ``sec`` leaves int32
        (before 1901 or after 2038)."""
        sec, nanosec = divmod(int(ns), NS_PER_S)
        if not -(2**31) <= sec < 2**31:
            raise ValueError(f"{ns} ns since the epoch does not fit builtin_interfaces/Time")
        return cls(sec, nanosec)

    @property
    def ns(self) -> int:
        """This time in ns since the epoch."""
        return self.sec * NS_PER_S + self.nanosec


TIME_TYPE = "builtin_interfaces/Time"  # its name in a ros2msg field line and MSG: header
Stamp = Annotated[Time, TIME_TYPE]  # a field holding a Time
#: the nested types a message field may have: ros2msg type name -> its class (primitives only)
NESTED: dict[str, type[Any]] = {TIME_TYPE: Time}
#: what separates the definitions of a ros2msg schema (rosbag2's, and Foxglove's parser's)
DEFINITION_SEPARATOR = "=" * 80


def field_types(cls: type[NamedTuple]) -> list[tuple[str, str]]:
    """``[(field name, ros2 type), …]`` of a message class, in order: a primitive,
    ``string``, or a type of :data:`NESTED`."""
    hints = typing.get_type_hints(cls, include_extras=True)
    out = []
    for name in cls._fields:
        meta = getattr(hints[name], "__metadata__", None)
        kind = meta[0] if meta else None
        if kind in NESTED and getattr(hints[name], "__origin__", None) is not NESTED[kind]:
            raise TypeError(f"{cls.__name__}.{name}: a {kind} field holds {NESTED[kind]}")
        if kind not in _PRIMITIVES and kind != "string" and kind not in NESTED:
            raise TypeError(f"{cls.__name__}.{name}: annotate with a daq.wire.cdr alias")
        out.append((name, kind))
    return out


def flat_fields(fields: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """``fields`` with each nested field's members inline, named ``field.member``
    (``stamp.sec``, ``stamp.nanosec``): the wire order, and the columns of a table."""
    out = []
    for name, kind in fields:
        if kind in NESTED:
            out += [(f"{name}.{member}", t) for member, t in field_types(NESTED[kind])]
        else:
            out.append((name, kind))
    return out


def definitions(kinds: typing.Iterable[str]) -> str:
    """The ros2msg definitions of the nested types ``kinds``, each after the separator line
    and ``MSG: <type>``, as they follow a message's own fields in its schema."""
    return "".join(f"{DEFINITION_SEPARATOR}\nMSG: {kind}\n"
                   + "".join(f"{t} {name}\n" for name, t in field_types(NESTED[kind]))
                   for kind in dict.fromkeys(kinds))


def _struct_format(fields: list[tuple[str, str]]) -> str:
    fmt, offset = "<4sB", 1
    for _, kind in fields:
        code, size = _PRIMITIVES[kind]
        pad = -offset % size
        fmt += "x" * pad + code
        offset += pad + size
    return fmt


def schema_text(fields: list[tuple[str, str]], doc: dict[str, str],
                enums: dict[str, type[enum.IntEnum] | type[enum.IntFlag]]) -> bytes:
    """The ``ros2msg`` text of ``fields``: one line each, ``# doc`` comments, and before a
    field of ``enums`` its members as constants of the field's type (``uint8 STATUS_FAULT=2``),
    where Foxglove looks for the names of a field's values; then the definitions of the nested
    types used (:func:`definitions`)."""
    unknown = set(enums) - {name for name, _ in fields}
    if unknown:
        raise TypeError(f"enums for fields that do not exist: {sorted(unknown)}")
    lines = []
    for name, kind in fields:
        for member in enums.get(name, ()):
            lines.append(f"{kind} {name.upper()}_{member.name}={int(member)}")
        lines.append(f"{kind} {name}" + (f"  # {doc[name]}" if name in doc else ""))
    nested = definitions(kind for _, kind in fields if kind in NESTED)
    return ("".join(line + "\n" for line in lines) + nested).encode()


class Codec(Generic[M]):
    """Encode/decode one message class to CDR bytes; ``schema`` is its ``ros2msg`` text, with
    the members of ``enums[field]`` as constants."""

    def __init__(self, cls: type[M], schema_name: str, version: int,
                 doc: dict[str, str] | None = None,
                 enums: dict[str, type[enum.IntEnum] | type[enum.IntFlag]] | None = None):
        fields = field_types(cls)
        self.cls = cls
        self.schema_name = schema_name
        self.version = version
        self.has_string = fields[-1][1] == "string"
        if any(kind == "string" for _, kind in fields[:-1]):
            raise TypeError(f"{cls.__name__}: a string may only be the last field")
        #: the wire's fields with nested ones inline (``stamp.sec``…): the tables' columns
        self.flat_fields = flat_fields(fields)
        self.columns = tuple(name for name, _ in self.flat_fields)
        #: (index, class) of the nested fields, in order
        self._nested = tuple((i, NESTED[kind]) for i, (_, kind) in enumerate(fields)
                             if kind in NESTED)
        fixed = self.flat_fields[:-1] if self.has_string else self.flat_fields
        self._struct = struct.Struct(_struct_format(fixed))
        self._compile(fields)
        self._doc, self._enums = doc, enums
        doc = {"version": "wire format version of this message", **(doc or {})}
        self.schema = schema_text([("version", "uint8"), *fields], doc, enums or {})
        self._make = cls._make

    @property
    def zenoh_encoding(self) -> str:
        """The zenoh encoding of this message's puts: ``application/cdr;<schema name>``."""
        return f"{ZENOH_CDR};{self.schema_name}"

    def without(self, fields: tuple[str, ...], version: int) -> "Codec":
        """The codec of an older wire version of this message: the same layout but ``fields``
        (which that version did not have yet). For reading old archives."""
        hints = typing.get_type_hints(self.cls, include_extras=True)
        missing = [f for f in fields if f not in hints]
        if missing:
            raise ValueError(f"{self.cls.__name__} has no field(s) {missing}")
        cls = NamedTuple(f"{self.cls.__name__}V{version}",  # type: ignore[misc]
                         [(f, hints[f]) for f in self.cls._fields if f not in fields])
        enums = {k: v for k, v in (self._enums or {}).items() if k not in fields}
        return Codec(cls, self.schema_name, version, self._doc, enums)

    def flat(self, msg: M) -> tuple:
        """The values of ``msg`` in :attr:`columns` order (nested fields' members inline);
        :class:`TypeError` names a nested field that does not hold its class."""
        try:
            return self._flat(msg)
        except TypeError:
            self._check_nested(msg)
            raise

    def from_flat(self, values: typing.Iterable[Any]) -> M:
        """The message of ``values`` in :attr:`columns` order (a table row)."""
        values = tuple(values)
        if len(values) != len(self.columns):
            raise ValueError(f"{self.cls.__name__}: {len(values)} values for the "
                             f"{len(self.columns)} columns {self.columns}")
        return self._make(self._nest0(values))

    def _check_nested(self, msg: Any) -> None:
        for i, cls in self._nested:
            if not isinstance(msg[i], cls):
                raise TypeError(f"{self.cls.__name__}.{self.cls._fields[i]}: a {cls.__name__} "
                                f"expected, got {msg[i]!r}")

    def _compile(self, fields: list[tuple[str, str]]) -> None:
        """The 1 kHz path as one generated expression each (every value indexed: no Python
        loop, no slice), from ``fields``: ``_flat(msg)``; ``_pack(msg)``, the bytes of a
        fixed-size message; ``_message(values)``, the message of the struct's values (after
        header and version); ``_nest0``/``_nest2``, the inverse of ``_flat`` on values from
        index 0 (all fields) or 2 (the struct's, without a string), as a plain tuple."""
        env: dict[str, Any] = {"new": tuple.__new__, "M": self.cls, "H": CDR_LE_HEADER,
                               "V": self.version, "pack": self._struct.pack}
        flat, nest = [], []  # per field: its values in the message; in the flat values
        j = 0  # the flat index
        for i, (_, kind) in enumerate(fields):
            if kind in NESTED:
                env[f"T{i}"] = NESTED[kind]
                n = len(NESTED[kind]._fields)
                flat += [f"m[{i}][{k}]" for k in range(n)]
                nest.append(f"new(T{i}, ({', '.join(f'v[o + {j + k}]' for k in range(n))},))")
                j += n
            else:
                flat.append(f"m[{i}]")
                nest.append(f"v[o + {j}]")
                j += 1
        fixed = len(fields) - self.has_string

        def code(parts: list[str], offset: int) -> str:
            return ", ".join(parts).replace("o + ", f"{offset} + " if offset else "") + ","

        self._flat = eval(f"lambda m: ({code(flat, 0)})", env)
        self._nest0 = eval(f"lambda v: ({code(nest, 0)})", env)
        self._nest2 = eval(f"lambda v: ({code(nest[:fixed], 2)})", env)
        self._message = eval(f"lambda v: new(M, ({code(nest[:fixed], 2)}))", env)
        if not self.has_string:
            self._pack = eval(f"lambda m: pack(H, V, {code(flat, 0)})", env)

    def encode(self, msg: M) -> bytes:
        """CDR bytes of ``msg`` (encapsulation header included)."""
        if not self.has_string:
            try:
                return self._pack(msg)
            except TypeError:  # a nested field that is not its class: say which
                self._check_nested(msg)
                raise
        values = self.flat(msg)
        head = self._struct.pack(CDR_LE_HEADER, self.version, *values[:-1])
        text = values[-1].encode() + b"\x00"
        pad = -(len(head) - 4) % 4
        return head + b"\x00" * pad + struct.pack("<I", len(text)) + text

    def decode(self, data: bytes | bytearray | memoryview) -> M:
        """The message in ``data``; :class:`CodecError` names what is wrong."""
        try:
            values = self._struct.unpack_from(data)
        except struct.error as err:
            if len(data) > 4:  # another wire version (of another length) says so first
                self._check_header(bytes(data[:4]), data[4])
            raise CodecError(f"{self.cls.__name__}: {len(data)} bytes is too short") from err
        if not self.has_string:
            if values[0] != CDR_LE_HEADER or values[1] != self.version or (
                    len(data) != self._struct.size):  # the common case in one test
                self._check_header(values[0], values[1])
                self._check_end(data, self._struct.size)
            return self._message(values)
        self._check_header(values[0], values[1])
        text, end = self._decode_text(data)
        self._check_end(data, end)
        return self._make(self._nest2(values) + (text,))

    def _check_header(self, encapsulation: bytes, version: int) -> None:
        if encapsulation[:2] != CDR_LE:
            raise CodecError(f"{self.cls.__name__}: not little-endian CDR ({encapsulation!r})")
        if not padding_options(*encapsulation[2:]):
            raise CodecError(f"{self.cls.__name__}: unsupported encapsulation options "
                             f"{encapsulation[2:].hex()} (only a padding count)")
        if version != self.version:
            raise CodecError(
                f"{self.cls.__name__}: wire version {version}, this software reads {self.version}")

    def _check_end(self, data: Any, end: int) -> None:
        """``data`` ends at ``end`` (the end of the last field), or is padded from there."""
        if len(data) == end:
            return
        if not padded_length(len(data), end):
            padded = f" or {end - end % 4 + 4} padded" if end % 4 else ""
            raise CodecError(f"{self.cls.__name__}: {len(data)} bytes, expected {end}{padded}")
        if any(bytes(data[end:])):
            raise CodecError(f"{self.cls.__name__}: {len(data) - end} bytes after the last "
                             "field are not zero padding")

    def _decode_text(self, data: Any) -> tuple[str, int]:
        """The trailing string field and where it ends."""
        start = self._struct.size + (-(self._struct.size - 4) % 4)
        try:
            (length,) = struct.unpack_from("<I", data, start)
            raw = bytes(data[start + 4: start + 4 + length])
        except struct.error as err:
            raise CodecError(f"{self.cls.__name__}: string header missing") from err
        if length == 0 or len(raw) != length or raw[-1] != 0:
            raise CodecError(f"{self.cls.__name__}: malformed string field")
        try:
            return raw[:-1].decode(), start + 4 + length
        except UnicodeDecodeError as err:
            raise CodecError(f"{self.cls.__name__}: string field is not UTF-8") from err


def padding_options(first: int, second: int) -> bool:
    """Whether the two encapsulation option bytes carry nothing but a padding count (XTypes
    1.3: its two low bits). Plain integer code: analysis/_mcap.py compiles it with numba."""
    return first == 0 and second <= MAX_PADDING


def padded_length(size: int, end: int) -> bool:
    """Whether a payload of ``size`` bytes is one whose fields end at ``end``, padded to a
    multiple of 4 bytes (padding content unchecked; compiled by analysis/_mcap.py too)."""
    return end < size <= end + MAX_PADDING and size % 4 == 0
