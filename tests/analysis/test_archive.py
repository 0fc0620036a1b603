"""analysis.archive: MCAP archives (daq.wire.archive layout) → tables, checked against the
official reader; foreign files (Fast CDR's padding, unknown records) and older wire versions.
Damaged files: test_archive_damage.py."""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.writer import CompressionType, Writer

from valvebench.analysis import _mcap, archive
from valvebench.analysis.archive import peek_metadata, read_run, record_dtype
from valvebench.analysis.recovery import recover
from valvebench.daq.recorder import ArchiveWriter, WriterOptions
from valvebench.daq.wire import EVENT, LEGACY, SAMPLE, STATE, TRUTH, BenchSample, Time
from valvebench.daq.wire.archive import RUN_METADATA

from ..daq.foreign_cdr import fastcdr_payloads
from .archive_files import (CODECS, KEYS, NAMES, ORIGIN_NS, assert_same, messages, official,
                            write_archive)

pytestmark = pytest.mark.usefixtures("copy_path")  # each test by index and by the kernel


def test_dtype_matches_the_codec_layout():
    for codec, msg in ((SAMPLE, messages(1)[0][1]), (STATE, messages(1)[1][1]),
                       (TRUTH, messages(1)[2][1])):
        data = codec.encode(msg)
        rec = np.frombuffer(data, record_dtype(codec))[0]
        assert record_dtype(codec).itemsize == len(data)
        assert rec["version"] == codec.version
        assert tuple(rec[f] for f in codec.columns) == pytest.approx(codec.flat(msg),
                                                                     nan_ok=True)


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.LZ4,
                                         CompressionType.NONE])
def test_round_trip_equals_the_official_reader(tmp_path, compression):
    path = write_archive(tmp_path / "r.mcap", messages(400), compression=compression)
    run = read_run(path)
    ref = official(path)
    assert run.warnings == []
    for name in ("sample", "state", "truth", "event"):
        assert_same(run.tables[name], ref[name])
    assert run.descriptor["law_params"] == {"gamma": [1.0, 2.0]}
    assert run.descriptor["seed"] == 3 and run.descriptor["from_channel"] is True
    assert run.bench_id == "rig-7"


def test_unchunked_file_and_selected_fields(tmp_path):
    path = write_archive(tmp_path / "u.mcap", messages(50), chunking=False)
    run = read_run(path, channels=("sample", "state"),
                   fields={"sample": ["stamp_ns", "seq"], "state": ["law"]})
    assert set(run.tables) == {"sample", "state"}
    assert list(run.tables["sample"].columns) == ["seq", "stamp_ns"]
    assert run.tables["sample"]["seq"].tolist() == list(range(50))
    assert run.tables["state"]["law"].tolist() == [3] * 50
    with pytest.raises(ValueError, match="unknown field"):
        read_run(path, fields={"sample": ["nope"]})


def test_descriptor_from_the_json_channel_when_no_metadata(tmp_path):
    path = write_archive(tmp_path / "j.mcap", messages(5), descriptor={"law": "pid"})
    assert read_run(path).descriptor["law"] == "pid"
    assert peek_metadata(path)[0] == {"law": "pid"}


def test_recorder_metadata(tmp_path):
    path = write_archive(tmp_path / "s.mcap", messages(5), recorder={"split_index": "2"})
    run, rec, start = peek_metadata(path)
    assert rec == {"split_index": 2} and run["law"] == "adaptive" and start > 0
    assert read_run(path).recorder == {"split_index": 2}


def test_wrong_version_messages_are_skipped_with_a_warning(tmp_path):
    msgs = messages(20)
    path = write_archive(tmp_path / "v.mcap", msgs, chunking=False)  # no chunk CRC
    raw = bytearray(path.read_bytes())
    at = raw.find(SAMPLE.encode(msgs[0][1]))
    raw[at + 4] = 9  # the version byte after the CDR header
    path.write_bytes(bytes(raw))
    run = read_run(path)
    assert run.tables["sample"]["seq"].tolist() == list(range(1, 20))
    assert len(run.warnings) == 1 and "1 message(s) skipped" in run.warnings[0]


def test_padded_payloads_fast_cdr_wrote_are_read(tmp_path):
    """Fast CDR's payloads (padding count in the options, zero-padded to 4 bytes), through
    the kernel (fixed-size) and the codecs (events); padding that is not zeros, or a byte
    too many, is refused. They are of the wire versions before the stamp, which their schemas
    name: the stamp's columns are NaN."""
    foreign = {c.schema_name: (c, p) for c, p in fastcdr_payloads()}
    path = tmp_path / "padded.mcap"
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=4096)
        w.start(profile="ros2", library="test")
        for j, (key, codec) in enumerate(CODECS.items()):
            recorded, payload = foreign[codec.schema_name]
            cid = w.register_channel(key, "cdr", w.register_schema(codec.schema_name,
                                                                   "ros2msg", recorded.schema))
            for i in range(10):
                w.add_message(cid, 100 * j + i, payload, 100 * j + i)
            bad = payload[:-1] + b"\x01" if payload[3] else payload + b"\x00"  # SimTruth: unpadded
            w.add_message(cid, 100 * j + 50, bad, 100 * j + 50)
        w.finish()
    run = read_run(path)
    for name, codec in (("sample", SAMPLE), ("state", STATE), ("truth", TRUTH),
                        ("event", EVENT)):
        recorded, payload = foreign[codec.schema_name]
        decoded = dict(zip(recorded.columns, recorded.flat(recorded.decode(payload))))
        table = run.tables[name]
        assert len(table) == 10 and list(table.columns) == list(codec.columns), name
        assert list(table.iloc[0]) == pytest.approx(
            [decoded.get(c, np.nan) for c in codec.columns], nan_ok=True), name
    assert len(run.warnings) == 4 and all("1 message(s) skipped" in w for w in run.warnings)


finite_or_not = st.floats(allow_nan=True, allow_infinity=True, width=64)
u64 = st.integers(0, 2 ** 64 - 1)
wall_times = st.builds(Time, st.integers(-(2**31), 2**31 - 1), st.integers(0, 2**32 - 1))
samples = st.lists(st.builds(BenchSample, u64, u64, wall_times, u64, finite_or_not, finite_or_not,
                             finite_or_not, finite_or_not, st.integers(0, 255),
                             st.integers(0, 255)), min_size=1, max_size=40)


@settings(max_examples=25, deadline=None)
@given(samples)
def test_any_samples_read_back_as_the_official_reader_decodes_them(tmp_path_factory, rows):
    path = write_archive(tmp_path_factory.mktemp("h") / "h.mcap",
                         [(KEYS.sample, r) for r in rows], chunk_size=512)
    got = read_run(path, channels=("sample",)).tables["sample"]
    assert_same(got, official(path)["sample"])
    big = any(r.seq >= 2 ** 63 for r in rows)
    assert got["seq"].dtype == (np.uint64 if big else np.int64)


def raw_record(opcode: int, content: bytes) -> bytes:
    """A record as the spec frames it: opcode (u8), content length (u64 LE), content."""
    return bytes([opcode]) + len(content).to_bytes(8, "little") + content


def test_unknown_record_types_are_skipped(tmp_path):
    path = tmp_path / "unknown.mcap"
    msgs = messages(100)
    with ArchiveWriter(path, KEYS.bench_id, WriterOptions(chunk_size=4096)) as w:
        for j, (key, msg) in enumerate(msgs):
            if j in (50, 150):
                w.flush()  # between two chunks: the writer keeps offsets by file.tell()
                w._file.write(raw_record(0x42, b"reserved for a later MCAP version")
                              + raw_record(0x99, b"\x00" * 40))  # an extension's
            w.write(key, CODECS[key].encode(msg), 10 + j)
    assert path.read_bytes().count(b"reserved for a later MCAP version") == 2
    run = read_run(path)
    assert run.warnings == [] and run.damage == []
    assert run.unknown_records == {0x42: 2, 0x99: 2}
    ref = official(path)  # mcap's own reader skips them too
    for name in ("sample", "state", "truth", "event"):
        assert_same(run.tables[name], ref[name])
    assert len(run.tables["sample"]) == 100


def samples_only(n: int) -> list[BenchSample]:
    return [msg for key, msg in messages(n) if key == KEYS.sample]


UNKNOWN = (raw_record(0x42, b"reserved for a later MCAP version")  # 0x01-0x7F: the spec's
           + raw_record(0x80, b"\x00" * 17) + raw_record(0xFF, b""))  # 0x80-0xFF: extensions


def official_with_unknown_records(path: Path, where: str) -> Path:
    """300 samples written by mcap's own Writer, with :data:`UNKNOWN` twice ``where``: between
    top-level records, inside a chunk (in its records: indexes and CRC stay right), or in the
    summary section (before the footer, the summary CRC recomputed)."""
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=2048, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="test")
        cid = w.register_channel(KEYS.sample, "cdr", w.register_schema(
            SAMPLE.schema_name, "ros2msg", SAMPLE.schema))
        for i, msg in enumerate(samples_only(300)):
            if where != "summary" and i in (100, 200):
                builder = (w._Writer__chunk_builder.record_writer if where == "chunk"
                           else w._Writer__record_builder)  # what the Writer writes next
                builder.write(UNKNOWN)
            w.add_message(cid, 10 + i, SAMPLE.encode(msg), 10 + i)
        w.add_metadata(RUN_METADATA, {"law": "pid"})
        w.finish()
    if where == "summary":
        raw = bytearray(path.read_bytes())
        footer = len(raw) - 8 - 29
        start = int.from_bytes(raw[footer + 9:footer + 17], "little")
        raw[footer:footer] = UNKNOWN * 2
        footer += 2 * len(UNKNOWN)
        raw[footer + 25:footer + 29] = zlib.crc32(raw[start:footer + 25]).to_bytes(4, "little")
        path.write_bytes(bytes(raw))
    return path


@pytest.mark.parametrize("where", ["data_section", "chunk", "summary"])
def test_unknown_records_in_a_file_mcap_wrote_are_skipped(tmp_path, where):
    path = official_with_unknown_records(tmp_path / f"{where}.mcap", where)
    assert path.read_bytes().count(b"reserved for a later MCAP version") == 2
    ref = official(path)["sample"]  # mcap's own reader skips them
    assert len(ref) == 300
    run = read_run(path, channels=("sample",))
    assert run.warnings == [] and run.damage == []
    counted = {} if where == "summary" else {0x42: 2, 0x80: 2, 0xFF: 2}  # data section only
    assert run.unknown_records == counted
    assert_same(run.tables["sample"], ref)
    with open(path, "rb") as f:  # the summary is still trusted (indexes, counts)
        assert _mcap.read_summary(f, path.stat().st_size).chunks
    assert peek_metadata(path)[0] == {"law": "pid"}
    report = recover(path, tmp_path / "recovered.mcap")
    assert report.gaps == [] and report.messages == 300
    assert_same(official(tmp_path / "recovered.mcap")["sample"], ref)


def test_an_unknown_record_whose_length_overruns_the_file_is_damage(tmp_path):
    """Skipped by its length, the length must still fit: framing lost is reported."""
    path = tmp_path / "overrun.mcap"
    with open(path, "wb") as f:
        w = Writer(f, use_chunking=False)
        w.start(profile="ros2", library="test")
        cid = w.register_channel(KEYS.sample, "cdr", w.register_schema(
            SAMPLE.schema_name, "ros2msg", SAMPLE.schema))
        for i, msg in enumerate(samples_only(10)):
            if i == 5:
                w._Writer__record_builder.write(b"\x80" + (1 << 40).to_bytes(8, "little"))
            w.add_message(cid, 10 + i, SAMPLE.encode(msg), 10 + i)
        w.finish()
    run = read_run(path, channels=("sample",))
    assert run.tables["sample"]["seq"].tolist() == list(range(5))
    (gap,) = run.damage
    assert "truncated record (opcode 0x80" in gap.reason and run.unknown_records == {}


def older(codec, msg):
    """``msg`` as the older wire version ``codec`` had it (its fields only)."""
    return codec.cls(*(getattr(msg, f) for f in codec.cls._fields))


@pytest.mark.parametrize("version", [0, 1], ids=["before the stamp", "before friction_hat_n"])
def test_messages_of_older_wire_versions_still_read(tmp_path, monkeypatch, version):
    """An archive recorded before the ``stamp`` (BenchSample and SimTruth v1, ControllerState
    v2), or before ControllerState v2 too (no ``friction_hat_n``), as its schemas say: every
    message reads, the fields of the current version it lacks NaN (the stamp's integer members
    as float NaN), everything else as recorded."""
    old = {k: LEGACY[c.schema_name][min(version, len(LEGACY[c.schema_name]) - 1)]
           for k, c in CODECS.items() if c.schema_name in LEGACY}
    for key, codec in old.items():
        monkeypatch.setitem(CODECS, key, codec)
    msgs = [(k, older(old[k], m) if k in old else m) for k, m in messages(50)]
    run = read_run(write_archive(tmp_path / "old.mcap", msgs))
    assert run.warnings == []
    for key, codec in old.items():
        table, current = run.tables[NAMES[key]], archive.CODECS[NAMES[key]]
        assert list(table.columns) == list(current.columns) and len(table) == 50
        lacking = [c for c in current.columns if c.split(".")[0] not in codec.cls._fields]
        assert {"stamp.sec", "stamp.nanosec"} <= set(lacking)
        assert ("friction_hat_n" in lacking) == (version == 1 and key == KEYS.state)
        assert all(table[c].dtype == np.float64 and table[c].isna().all() for c in lacking)
        sent = [m for k, m in msgs if k == key]
        assert table["stamp_ns"].tolist() == [m.stamp_ns for m in sent]
        if key != KEYS.state:
            assert table["position_m"].tolist() == [m.position_m for m in sent]
    states = run.tables["state"]
    sent = [m for k, m in msgs if k == KEYS.state]
    assert states["force_n"].tolist() == [m.force_n for m in sent]
    assert states["law"].tolist() == [m.law for m in sent]
    only = read_run(tmp_path / "old.mcap", channels=("sample",), fields={"sample": ["stamp"]})
    assert list(only.tables["sample"].columns) == ["stamp.sec", "stamp.nanosec"]


def test_the_stamp_reads_as_two_integer_columns(good):
    """The current version: ``stamp.sec`` (int32) and ``stamp.nanosec`` (uint32), the origin
    + stamp_ns of each message; a table asks for them by the field's name."""
    run = read_run(good, fields={"sample": ["stamp_ns", "stamp"], "state": ["stamp"]})
    sample = run.tables["sample"]
    assert list(sample.columns) == ["stamp_ns", "stamp.sec", "stamp.nanosec"]
    assert (sample["stamp.sec"].dtype, sample["stamp.nanosec"].dtype) == (np.int32, np.uint32)
    wall = sample["stamp.sec"].astype(np.int64) * 10**9 + sample["stamp.nanosec"]
    assert (wall - sample["stamp_ns"] == ORIGIN_NS).all() and len(sample) == 600
    assert list(run.tables["state"].columns) == ["stamp.sec", "stamp.nanosec"]
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['stamp.s'\]"):
        read_run(good, fields={"sample": ["stamp.s"]})


def test_a_schema_of_no_known_version_reads_as_the_current_one():
    fields = archive.schema_fields(b"uint8 version\nfloat64 a  # N\nuint8 B_C=1\nint32 b\n")
    assert fields == ("version", "a", "b")
    assert archive.recorded_codec(STATE, b"uint8 version\nfloat64 x\n") is STATE
    assert archive.recorded_codec(STATE, STATE.schema) is STATE
