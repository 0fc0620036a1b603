"""analysis.archive: MCAP archives (daq.wire.archive layout) → tables, checked against the
official reader; damaged and foreign files."""

from __future__ import annotations

import json
import zlib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from valvebench.analysis import _mcap, _reader, archive
from valvebench.analysis.archive import ArchiveError, peek_metadata, read_run, record_dtype
from valvebench.analysis.recovery import recover
from valvebench.daq.recorder import ArchiveWriter, WriterOptions
from valvebench.daq.wire import (EVENT, LEGACY, SAMPLE, STATE, TRUTH, BenchEvent, BenchKeys,
                                 BenchSample, ControllerState, SimTruth, Time)
from valvebench.daq.wire.archive import JSON_SCHEMA, RECORDER_METADATA, RUN_METADATA

from ..daq.foreign_cdr import fastcdr_payloads

KEYS = BenchKeys("rig-7")
ORIGIN_NS = 1_798_000_000 * 10**9  # the wall-clock time of bench time 0
CODECS = {KEYS.sample: SAMPLE, KEYS.state: STATE, KEYS.truth: TRUTH, KEYS.event: EVENT}
NAMES = {KEYS.sample: "sample", KEYS.state: "state", KEYS.truth: "truth", KEYS.event: "event"}
DESCRIPTOR = {"bench_id": "rig-7", "law": "adaptive", "seed": 3, "profile": "paper_sine",
              "law_params": {"gamma": [1.0, 2.0]}}


def messages(n: int, t0_ns: int = 1_000_000_000) -> list[tuple[str, object]]:
    """(key, message) of ``n`` bench periods: sample, state, truth; an event every 100."""
    out = []
    for i in range(n):
        stamp = t0_ns + i * 1_000_000
        x = 1e-3 * np.sin(i / 50.0)
        wall = Time.of_ns(ORIGIN_NS + stamp)
        out.append((KEYS.sample, BenchSample(i, stamp, wall, stamp + 7, x + 1e-7, 2.5e6, 2.4e6,
                                             0.1 * i, i % 256, 1)))
        out.append((KEYS.state, ControllerState(
            i, stamp, wall, x, 0.02 * np.cos(i / 50.0), x, 0.0, 1e-9, 1e-7, 0.0, float("nan"),
            0.0, 1e6 + i, 2e3, 1e3, 4.0, 3.0, 0.1, 12.5, 3)))
        out.append((KEYS.truth, SimTruth(stamp, wall, x, 0.0, 1e-6, 5.0, 6.0, *[float(i)] * 9)))
        if i % 100 == 0:
            out.append((KEYS.event, BenchEvent(stamp, i, i // 100 + 1, 0.5, 11, 0,
                                               f"deadline miss {i}")))
    return out


def write_archive(path: Path, msgs, *, compression=CompressionType.ZSTD, chunk_size=4096,
                  descriptor=DESCRIPTOR, chunking=True, recorder=None) -> Path:
    """A run archive laid out as daq.wire.archive says, written with mcap's Writer."""
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=chunk_size, compression=compression, use_chunking=chunking)
        w.start(profile="ros2", library="test")
        ids = {}
        for key, codec in CODECS.items():
            sid = w.register_schema(codec.schema_name, "ros2msg", codec.schema)
            ids[key] = w.register_channel(key, "cdr", sid)
        jid = w.register_channel(KEYS.run, "json",
                                 w.register_schema("run", "jsonschema", JSON_SCHEMA))
        w.add_message(jid, 1, json.dumps({**descriptor, "from_channel": True}).encode(), 1)
        for j, (key, msg) in enumerate(msgs):
            w.add_message(ids[key], 10 + j, CODECS[key].encode(msg), 10 + j, sequence=j)
        if descriptor:
            w.add_metadata(RUN_METADATA, {k: v if isinstance(v, str) else json.dumps(v)
                                          for k, v in descriptor.items()})
        if recorder:
            w.add_metadata(RECORDER_METADATA, recorder)
        w.finish()
    return path


def official(path: Path, without: tuple[int, int] | None = None) -> dict[str, pd.DataFrame]:
    """Tables through mcap's own reader and the codecs' decode; ``without``: leave out the
    messages logged in that (start, end) span (a chunk's: every log time here is unique)."""
    rows = {n: [] for n in NAMES.values()}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if without and without[0] <= message.log_time <= without[1]:
                continue
            if channel.topic in CODECS:
                rows[NAMES[channel.topic]].append(CODECS[channel.topic].decode(message.data))
    by_name = {NAMES[k]: c for k, c in CODECS.items()}
    return {n: pd.DataFrame.from_records([by_name[n].flat(m) for m in r],
                                         columns=list(by_name[n].columns))
            for n, r in rows.items()}


def assert_same(got: pd.DataFrame, ref: pd.DataFrame) -> None:
    assert list(got.columns) == list(ref.columns)
    assert len(got) == len(ref)
    for col in ref.columns:
        a, b = got[col].to_numpy(), ref[col].to_numpy()
        if a.dtype.kind == "f":
            np.testing.assert_array_equal(a, b.astype(float))  # NaN == NaN here
        else:
            assert a.tolist() == b.tolist(), col


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    return write_archive(tmp_path_factory.mktemp("a") / "run.mcap", messages(600))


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


def chunk_indexes(path: Path) -> list:
    """The Chunk Index records of the file's summary, in file order."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)


def chunk_spans(path: Path) -> list[tuple[int, int]]:
    """(offset, length) of each Chunk record, from the file's summary."""
    return [(c.chunk_start_offset, c.chunk_length) for c in chunk_indexes(path)]


def times(index) -> tuple[int, int]:
    return index.message_start_time, index.message_end_time


def flipped(src: Path, dst: Path, *offsets: int) -> Path:
    """``src`` with every bit of the bytes at ``offsets`` flipped, as ``dst``."""
    raw = bytearray(src.read_bytes())
    for offset in offsets:
        raw[offset] ^= 0xFF
    dst.write_bytes(bytes(raw))
    return dst


def assert_lost_only(run, src: Path, index) -> None:
    """``run`` holds every message of ``src`` except those of the chunk at ``index``."""
    ref = official(src, without=times(index))
    for name in ("sample", "state", "truth", "event"):
        assert_same(run.tables[name], ref[name])
    assert len(run.tables["sample"]) < len(official(src)["sample"])


def truncated(src: Path, dst: Path, size: int) -> Path:
    dst.write_bytes(src.read_bytes()[:size])
    return dst


def is_prefix(got: pd.DataFrame, ref: pd.DataFrame) -> None:
    assert_same(got, ref.iloc[:len(got)].reset_index(drop=True))


@pytest.mark.parametrize("where", ["mid_chunk", "mid_record_header", "after_chunk",
                                   "no_footer"])
def test_truncated_file_is_read_up_to_the_damage(tmp_path, good, where):
    chunks = chunk_spans(good)
    (c3, l3), (c4, _) = chunks[3], chunks[4]
    size = {"mid_chunk": c3 + l3 // 2, "mid_record_header": c3 + 4, "after_chunk": c4,
            "no_footer": chunks[-1][0] + chunks[-1][1]}[where]
    path = truncated(good, tmp_path / f"cut_{where}.mcap", size)
    run = read_run(path)
    ref = official(good)
    assert len(run.warnings) == 1
    warning = run.warnings[0]
    assert str(path) in warning and "damaged at byte" in warning
    offset = int(warning.split("damaged at byte ")[1].split()[0])
    assert offset == (c3 if where != "after_chunk" and where != "no_footer" else size)
    n = len(run.tables["sample"])
    assert 0 < n <= len(ref["sample"])
    if where == "no_footer":
        assert n == len(ref["sample"])
    else:
        assert n < len(ref["sample"])
    for name in ("sample", "state", "truth", "event"):
        is_prefix(run.tables[name], ref[name])


def test_corrupt_chunk_loses_only_that_chunk(tmp_path, good):
    index = chunk_indexes(good)[2]
    start, length = index.chunk_start_offset, index.chunk_length
    path = flipped(good, tmp_path / "corrupt.mcap", start + length - 20)  # compressed records
    run = read_run(path)
    assert len(run.warnings) == 1 and f"damaged at byte {start} " in run.warnings[0]
    assert str(path) in run.warnings[0] and "chunk skipped" in run.warnings[0]
    assert run.damaged_chunks == 1
    (gap,) = run.damage
    assert (gap.offset, gap.lost, gap.start_ns, gap.end_ns) == (start, "chunk", *times(index))
    assert_lost_only(run, good, index)


def test_crc_mismatch_of_an_uncompressed_chunk(tmp_path):
    src = write_archive(tmp_path / "n.mcap", messages(300), compression=CompressionType.NONE)
    chunks = chunk_spans(src)
    raw = bytearray(src.read_bytes())
    start, length = chunks[1]
    raw[start + length - 3] ^= 0x01  # a payload byte: lengths still parse
    src.write_bytes(bytes(raw))
    run = read_run(src)
    assert "CRC" in run.warnings[0] and f"byte {start} " in run.warnings[0]


def test_crc_of_a_compressed_chunk_is_checked_unless_skipped(tmp_path, good):
    index = chunk_indexes(good)[2]
    start = index.chunk_start_offset
    path = flipped(good, tmp_path / "crc.mcap", start + 9 + 24)  # the stored CRC
    ref = official(good)
    run = read_run(path, validate_crcs=False)
    assert run.warnings == []
    assert_same(run.tables["sample"], ref["sample"])
    run = read_run(path)
    assert len(run.warnings) == 1 and "CRC" in run.warnings[0]
    assert f"damaged at byte {start} " in run.warnings[0]
    assert_lost_only(run, good, index)


@pytest.mark.parametrize("damage", [None, "corrupt", "truncated"])
def test_chunks_in_many_batches_stay_in_file_order(tmp_path, good, monkeypatch, damage):
    monkeypatch.setattr(_reader, "_BATCH", 1)  # a batch per chunk, the fewest ahead
    monkeypatch.setattr(_reader, "_AHEAD", 1)
    chunks = chunk_indexes(good)
    index = chunks[len(chunks) // 2]
    start, length = index.chunk_start_offset, index.chunk_length
    raw = bytearray(good.read_bytes())
    if damage == "corrupt":
        raw[start + length - 20] ^= 0xFF
    elif damage == "truncated":
        raw = raw[:start + length // 2]
    path = tmp_path / "batches.mcap"
    path.write_bytes(bytes(raw))
    run = read_run(path)
    ref = official(good)
    assert len(run.warnings) == (damage is not None)
    if damage == "corrupt":
        assert_lost_only(run, good, index)
        return
    for name in ("sample", "state", "truth", "event"):
        if damage:
            assert len(run.tables[name]) < len(ref[name])
            is_prefix(run.tables[name], ref[name])
        else:
            assert_same(run.tables[name], ref[name])


def test_not_an_mcap_file(tmp_path):
    path = tmp_path / "notes.mcap"
    path.write_text("this is a text file, not a recording\n")
    with pytest.raises(ArchiveError, match="is not an MCAP file"):
        read_run(path)
    with pytest.raises(ArchiveError, match="cannot open"):
        read_run(tmp_path / "absent.mcap")
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(ArchiveError, match="not an MCAP file"):
        read_run(tmp_path / "empty.mcap")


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


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    """An archive of 600 bench periods written by the recorder's ArchiveWriter (zstd, small
    chunks so that there are many), every log time unique."""
    path = tmp_path_factory.mktemp("w") / "recorded.mcap"
    with ArchiveWriter(path, KEYS.bench_id, WriterOptions(chunk_size=4096)) as w:
        w.set_run(DESCRIPTOR)
        for j, (key, msg) in enumerate(messages(600)):
            w.write(key, CODECS[key].encode(msg), 10 + j)
    return path


def chunk_holding(path: Path, fraction: float):
    """The Chunk Index of the chunk that holds the byte at ``fraction`` of the file (or the
    first one after it)."""
    at = int(fraction * path.stat().st_size)
    return next(c for c in chunk_indexes(path) if c.chunk_start_offset + c.chunk_length > at)


@pytest.mark.parametrize("fraction", [0.11, 0.5, 0.89])
def test_one_flipped_byte_in_chunk_k_loses_only_chunk_k(tmp_path, recorded, fraction):
    index = chunk_holding(recorded, fraction)
    start, length = index.chunk_start_offset, index.chunk_length
    run = read_run(flipped(recorded, tmp_path / "flip.mcap", start + length // 2))
    assert [g.offset for g in run.damage] == [start] and run.damaged_chunks == 1
    assert_lost_only(run, recorded, index)


def test_damaged_first_chunk_loses_only_its_messages(tmp_path, recorded):
    """The first chunk defines the channels: the summary repeats them."""
    index = chunk_indexes(recorded)[0]
    start = index.chunk_start_offset
    run = read_run(flipped(recorded, tmp_path / "first.mcap", start + index.chunk_length // 2))
    assert [(g.offset, g.lost) for g in run.damage] == [(start, "chunk")]
    assert_lost_only(run, recorded, index)


@pytest.mark.parametrize("where", ["opcode", "length_msb", "length_lsb", "length_2nd"])
def test_damaged_chunk_header_is_read_by_the_index(tmp_path, recorded, where):
    """A flipped byte in a chunk's opcode or record length: the summary's index says where
    the chunk is and how long, so nothing is lost (the chunk's CRC checks what is read)."""
    chunks = chunk_indexes(recorded)
    index = chunks[len(chunks) // 3]
    start = index.chunk_start_offset
    byte = {"opcode": start, "length_msb": start + 8, "length_lsb": start + 1,
            "length_2nd": start + 2}[where]  # a little longer / shorter, or far beyond
    run = read_run(flipped(recorded, tmp_path / f"{where}.mcap", byte))
    assert [(g.offset, g.lost) for g in run.damage] == [(start, "header")]
    assert len(run.warnings) == 1 and "read where the summary's index puts it" in run.warnings[0]
    ref = official(recorded)
    for name in ("sample", "state", "truth", "event"):
        assert_same(run.tables[name], ref[name])


def test_lost_framing_resumes_at_the_next_indexed_chunk(tmp_path, recorded):
    """A flipped length of a record that is not a chunk (the Header, before chunk 0)."""
    chunks = chunk_indexes(recorded)
    run = read_run(flipped(recorded, tmp_path / "header.mcap", 8 + 8))
    (gap,) = run.damage
    assert (gap.offset, gap.lost) == (8, "resync")
    assert gap.resumed_at == chunks[0].chunk_start_offset
    ref = official(recorded)
    for name in ("sample", "state", "truth", "event"):
        assert_same(run.tables[name], ref[name])


def test_message_indexes_are_passed_over_unread(tmp_path, recorded):
    """A flipped length of a message index after chunk k costs nothing: the summary sizes a
    chunk's message indexes, and the reader, which needs none, reads past them."""
    chunks = chunk_indexes(recorded)
    k = chunks[len(chunks) // 3]
    after = k.chunk_start_offset + k.chunk_length  # chunk k's first message index
    run = read_run(flipped(recorded, tmp_path / "mi.mcap", after + 8))
    assert run.damage == [] and run.warnings == []
    ref = official(recorded)
    for name in ("sample", "state", "truth", "event"):
        assert_same(run.tables[name], ref[name])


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


def test_any_one_flipped_byte_loses_at_most_the_chunk_that_holds_it(tmp_path, recorded):
    """A sweep over the whole file (data section, summary, footer): the reader never raises,
    and the samples it misses are all of one chunk, the one holding the byte."""
    size = recorded.stat().st_size
    chunks = chunk_indexes(recorded)
    with open(recorded, "rb") as f:
        log_time = {SAMPLE.decode(m.data).seq: m.log_time
                    for _, _, m in make_reader(f).iter_messages(topics=[KEYS.sample])}
    every = list(log_time)
    for byte in range(8, size - 8, size // 97):
        run = read_run(flipped(recorded, tmp_path / "sweep.mcap", byte))
        missing = set(every) - set(run.tables["sample"]["seq"].tolist())
        if missing:
            (k,) = [c for c in chunks if c.chunk_start_offset <= byte
                    < c.chunk_start_offset + c.chunk_length]
            assert all(times(k)[0] <= log_time[s] <= times(k)[1] for s in missing), byte
            assert run.damaged_chunks == 1, byte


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
