"""Round trips of every wire message and every DBC message (property-based)."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from valvebench.daq import frames
from mcap_ros2._dynamic import generate_dynamic
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from valvebench.daq.wire import (COMMAND, EVENT, LEGACY, SAMPLE, STATE, TRUTH, BenchKeys,
                                 BenchStatus, CodecError, ControlLaw, EventKind, Time,
                                 codec_for_key, decode_known)
from valvebench.daq.wire.cdr import CDR_LE_HEADER, NESTED, field_types
from valvebench.daq.wire.dbc import bench_database

from .foreign_cdr import fastcdr_payloads

PRIMITIVE = {
    "uint8": st.integers(0, 2**8 - 1), "uint16": st.integers(0, 2**16 - 1),
    "uint32": st.integers(0, 2**32 - 1), "uint64": st.integers(0, 2**64 - 1),
    "int32": st.integers(-(2**31), 2**31 - 1), "int64": st.integers(-(2**63), 2**63 - 1),
    "bool": st.booleans(), "float64": st.floats(allow_nan=False), "string": st.text(),
}


def messages(cls):
    """Messages of class ``cls``, nested fields drawn member by member."""
    return st.builds(cls, *[messages(NESTED[kind]) if kind in NESTED else PRIMITIVE[kind]
                            for _, kind in field_types(cls)])


@pytest.mark.parametrize("codec", [SAMPLE, COMMAND, EVENT, TRUTH, STATE], ids=lambda c: c.schema_name)
@given(data=st.data())
def test_every_wire_message_round_trips(codec, data):
    msg = data.draw(messages(codec.cls))
    assert codec.decode(codec.encode(msg)) == msg
    assert codec.from_flat(codec.flat(msg)) == msg and len(codec.flat(msg)) == len(codec.columns)


@given(current=st.floats(allow_nan=True, allow_infinity=True))
def test_non_finite_values_survive_the_wire_so_the_daq_can_reject_them(current):
    cmd = COMMAND.cls(1, 2, 3, current, True)
    back = COMMAND.decode(COMMAND.encode(cmd))
    assert back.current_a == current or (math.isnan(current) and math.isnan(back.current_a))


def test_bad_payloads_name_what_is_wrong():
    good = SAMPLE.encode(SAMPLE.cls(1, 2, Time(3, 4), 5, 0.0, 0.0, 0.0, 0.0, 0, 0))
    with pytest.raises(CodecError, match="too short"):
        SAMPLE.decode(good[:10])
    with pytest.raises(CodecError, match="expected"):
        SAMPLE.decode(good + b"\x00")
    with pytest.raises(CodecError, match="little-endian CDR"):
        SAMPLE.decode(b"\x00\x00" + good[2:])
    with pytest.raises(CodecError, match="wire version 9"):
        SAMPLE.decode(good[:4] + b"\x09" + good[5:])
    ev = EVENT.encode(EVENT.cls(1, 2, 3, 4.0, 5, 6, "x"))
    with pytest.raises(CodecError, match="string"):
        EVENT.decode(ev[:-1])


@pytest.mark.parametrize("codec, payload", fastcdr_payloads(),
                         ids=lambda x: getattr(x, "schema_name", ""))
def test_payloads_fast_cdr_wrote_decode_with_their_padding(codec, payload):
    """Fast CDR puts the padding count in the encapsulation options and RTPS delivers the
    payload zero-padded to 4 bytes; the fields are the ones this codec writes."""
    pad = payload[3]
    assert len(payload) % 4 == 0 and payload[2] == 0 and pad <= 3
    msg = codec.decode(payload)
    assert codec.encode(msg) == CDR_LE_HEADER + payload[4:len(payload) - pad]
    assert codec.decode(payload[:len(payload) - pad]) == msg  # the padding stripped


def test_padding_is_zeros_to_a_4_byte_boundary_and_nothing_else():
    sample, padded = next((c, p) for c, p in fastcdr_payloads()
                          if c.schema_name == SAMPLE.schema_name)
    assert sample.version == 1  # before the stamp
    assert len(padded) == 72 and sample.decode(padded).seq == 7  # 70 bytes of fields
    with pytest.raises(CodecError, match="71 bytes, expected 70 or 72 padded"):
        sample.decode(padded[:71])  # not to a 4-byte boundary
    with pytest.raises(CodecError, match="76 bytes, expected 70 or 72 padded"):
        sample.decode(padded + b"\x00" * 4)  # oversize
    with pytest.raises(CodecError, match="2 bytes after the last field are not zero padding"):
        sample.decode(padded[:71] + b"\x01")
    with pytest.raises(CodecError, match="encapsulation options 0100"):
        sample.decode(padded[:2] + b"\x01\x00" + padded[4:])
    with pytest.raises(CodecError, match="encapsulation options 0004"):
        sample.decode(padded[:2] + b"\x00\x04" + padded[4:])
    truth = TRUTH.encode(TRUTH.from_flat([0] * len(TRUTH.columns)))  # ends on a 4-byte boundary
    with pytest.raises(CodecError, match=r"expected \d+$"):
        TRUTH.decode(truth + b"\x00")
    ev = EVENT.encode(EVENT.cls(1, 2, 3, 4.0, 5, 6, "xy"))  # the string ends at byte 55
    assert len(ev) == 55 and EVENT.decode(ev + b"\x00").detail == "xy"
    with pytest.raises(CodecError, match="60 bytes, expected 55 or 56 padded"):
        EVENT.decode(ev + b"\x00" * 5)  # trailing bytes after a string: ignored before


def test_cdr_layout_is_what_a_ros2_cdr_reader_expects():
    """Field offsets follow XCDR1 alignment: uint8 version, then 8-byte aligned uint64s."""
    data = COMMAND.encode(COMMAND.cls(7, 8, 9, 0.5, True))
    assert data[:4] == b"\x00\x01\x00\x00" and data[4] == 1
    assert struct.unpack_from("<QQQd?", data, 4 + 8) == (7, 8, 9, 0.5, True)
    assert COMMAND.schema.decode().splitlines()[0] == "uint8 version  # wire format version of this message"


@pytest.mark.parametrize("codec, field, enum_cls", [(SAMPLE, "status", BenchStatus),
                                                    (EVENT, "kind", EventKind),
                                                    (STATE, "law", ControlLaw)])
def test_schema_constants_name_the_enum_members_right_before_their_field(codec, field, enum_cls):
    """As rosbags and mcap-ros2-support parse the schema; Foxglove labels a field with the
    constants of its type just before it."""
    text = codec.schema.decode()
    constants, fields = get_types_from_msg(text, codec.schema_name)[codec.schema_name]
    expected = {f"{field.upper()}_{m.name}": m.value for m in enum_cls}
    assert {name: value for name, _, value in constants} == expected
    assert [name for name, _ in fields] == ["version", *codec.cls._fields]
    store = get_typestore(Stores.EMPTY)
    store.register({codec.schema_name: (constants, fields)})
    assert getattr(store.types[codec.schema_name], next(iter(expected))) == 1
    lines = text.splitlines()
    at = next(i for i, line in enumerate(lines) if line.split()[1] == field)
    kind = lines[at].split()[0]
    assert lines[at - len(expected):at] == [f"{kind} {n}={v}" for n, v in expected.items()]
    generate_dynamic(codec.schema_name, text)  # mcap-ros2-support's parser takes it too


def test_every_published_key_has_its_codec():
    keys = BenchKeys("lab-3")
    assert codec_for_key(keys, keys.sample) is SAMPLE
    assert codec_for_key(keys, keys.command) is COMMAND
    assert codec_for_key(keys, keys.truth) is TRUTH
    assert codec_for_key(keys, keys.state) is STATE
    assert codec_for_key(keys, keys.status) is None
    with pytest.raises(ValueError):
        BenchKeys("a/b")


def _signal_values(message):
    """Raw integer signal values inside each signal's bit width and declared range."""
    fields = {}
    for sig in message.signals:
        lo, hi = (-(2 ** (sig.length - 1)), 2 ** (sig.length - 1) - 1) if sig.is_signed \
            else (0, 2**sig.length - 1)
        lo = max(lo, math.ceil((sig.minimum - sig.offset) / sig.scale - 1e-9))
        hi = min(hi, math.floor((sig.maximum - sig.offset) / sig.scale + 1e-9))
        fields[sig.name] = st.integers(lo, hi)
    return st.fixed_dictionaries(fields)


@pytest.mark.parametrize("message", bench_database().messages, ids=lambda m: m.name)
@given(data=st.data())
def test_every_dbc_message_round_trips(message, data):
    raw = data.draw(_signal_values(message))
    encoded = message.encode(raw, scaling=False)
    assert message.decode(encoded, scaling=False) == raw
    scaled = message.decode(encoded)
    assert message.decode(message.encode(scaled, strict=False)) == pytest.approx(scaled)


@given(position=st.floats(-0.1, 0.1), t=st.floats(0, 1e5))
def test_the_spool_frame_resolves_position_to_0_05_um(position, t):
    _, signals = frames.decode(frames.spool_frame(position, t))
    assert abs(signals["SpoolPosition"] - position) <= 0.5 * 5e-8 + 1e-15


def test_time_is_ros_builtin_time_of_ns_since_the_epoch():
    ns = 1_798_000_123_456_789_012
    assert Time.of_ns(ns) == Time(1_798_000_123, 456_789_012) and Time.of_ns(ns).ns == ns
    assert Time.of_ns(-1) == Time(-1, 999_999_999)  # nanosec stays in [0, 1e9), as ROS's
    with pytest.raises(ValueError, match="does not fit builtin_interfaces/Time"):
        Time.of_ns(2**31 * 10**9)  # 2038: past int32 seconds


@pytest.mark.parametrize("codec", [SAMPLE, TRUTH, STATE], ids=lambda c: c.schema_name)
def test_the_stamp_is_a_nested_builtin_time_for_ros_tools(codec):
    """The schema names the field's type and appends its definition as rosbag2 does; rosbags
    and mcap-ros2-support parse it and decode the stamp where the CDR layout puts it (inline,
    int32 + uint32 after the uint64 stamp_ns)."""
    text = codec.schema.decode()
    assert "builtin_interfaces/Time stamp" in [line.split("#")[0].strip()
                                               for line in text.splitlines()]
    assert text.endswith("=" * 80 + "\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n")
    types = get_types_from_msg(text, codec.schema_name)
    assert [f for f, _ in types["builtin_interfaces/msg/Time"][1]] == ["sec", "nanosec"]
    stamp = Time(1_798_000_000, 123_456_789)
    values = [stamp.ns - 1 if c == "stamp_ns" else 0 for c in codec.columns]
    msg = codec.from_flat(values)._replace(stamp=stamp)
    data = codec.encode(msg)
    at = 4 + 8 + 8 * (codec is not TRUTH)  # header + version (8-aligned) + a uint64 before
    assert struct.unpack_from("<QiI", data, at) == (stamp.ns - 1, stamp.sec, stamp.nanosec)
    decoded = generate_dynamic(codec.schema_name, text)[codec.schema_name](data)
    assert (decoded.stamp.sec, decoded.stamp.nanosec) == stamp


def test_a_stamp_of_the_wrong_type_is_named():
    msg = SAMPLE.cls(1, 2, 3, 4, 0.0, 0.0, 0.0, 0.0, 0, 0)
    with pytest.raises(TypeError, match=r"BenchSample.stamp: a Time expected, got 3"):
        SAMPLE.encode(msg)


@pytest.mark.parametrize("codec", [SAMPLE, TRUTH, STATE], ids=lambda c: c.schema_name)
def test_the_versions_before_the_stamp_still_decode(codec):
    """Payloads of the older versions (bytes their codecs in LEGACY write) decode there and
    through decode_known, which the recorder uses; the current codec names the version."""
    for old in LEGACY[codec.schema_name]:
        assert old.version < codec.version and "stamp" not in old.cls._fields
        assert "builtin_interfaces" not in old.schema.decode()
        msg = old.cls(*[0.5 if kind == "float64" else 7 for _, kind in field_types(old.cls)])
        data = old.encode(msg)
        assert data[4] == old.version and decode_known(codec, data) == msg
        with pytest.raises(CodecError, match=f"wire version {old.version}, this software "
                                             f"reads {codec.version}"):
            codec.decode(data)
    with pytest.raises(CodecError, match="wire version 99"):
        decode_known(codec, codec.encode(codec.from_flat([0] * len(codec.columns)))[:4]
                     + b"\x63" + b"\x00" * 200)
