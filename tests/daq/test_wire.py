"""Round trips of every wire message and every DBC message (property-based)."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from daq import frames
from daq.wire import COMMAND, EVENT, SAMPLE, STATE, TRUTH, BenchKeys, CodecError, codec_for_key
from daq.wire.cdr import field_types
from daq.wire.dbc import bench_database

PRIMITIVE = {
    "uint8": st.integers(0, 2**8 - 1), "uint16": st.integers(0, 2**16 - 1),
    "uint32": st.integers(0, 2**32 - 1), "uint64": st.integers(0, 2**64 - 1),
    "int64": st.integers(-(2**63), 2**63 - 1), "bool": st.booleans(),
    "float64": st.floats(allow_nan=False), "string": st.text(),
}


def messages(codec):
    return st.builds(codec.cls, *[PRIMITIVE[kind] for _, kind in field_types(codec.cls)])


@pytest.mark.parametrize("codec", [SAMPLE, COMMAND, EVENT, TRUTH, STATE], ids=lambda c: c.schema_name)
@given(data=st.data())
def test_every_wire_message_round_trips(codec, data):
    msg = data.draw(messages(codec))
    assert codec.decode(codec.encode(msg)) == msg


@given(current=st.floats(allow_nan=True, allow_infinity=True))
def test_non_finite_values_survive_the_wire_so_the_daq_can_reject_them(current):
    cmd = COMMAND.cls(1, 2, 3, current, True)
    back = COMMAND.decode(COMMAND.encode(cmd))
    assert back.current_a == current or (math.isnan(current) and math.isnan(back.current_a))


def test_bad_payloads_name_what_is_wrong():
    good = SAMPLE.encode(SAMPLE.cls(1, 2, 3, 0.0, 0.0, 0.0, 0.0, 0, 0))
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


def test_cdr_layout_is_what_a_ros2_cdr_reader_expects():
    """Field offsets follow XCDR1 alignment: uint8 version, then 8-byte aligned uint64s."""
    data = COMMAND.encode(COMMAND.cls(7, 8, 9, 0.5, True))
    assert data[:4] == b"\x00\x01\x00\x00" and data[4] == 1
    assert struct.unpack_from("<QQQd?", data, 4 + 8) == (7, 8, 9, 0.5, True)
    assert COMMAND.schema.decode().splitlines()[0] == "uint8 version  # wire format version of this message"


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
