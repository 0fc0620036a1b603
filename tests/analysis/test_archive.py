"""analysis.archive: MCAP archives (daq.wire.archive layout) → tables, checked against the
official reader; damaged and foreign files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from analysis import archive
from analysis.archive import ArchiveError, peek_metadata, read_run, record_dtype
from daq.wire import (EVENT, SAMPLE, STATE, TRUTH, BenchEvent, BenchKeys, BenchSample,
                      ControllerState, SimTruth)
from daq.wire.archive import JSON_SCHEMA, RECORDER_METADATA, RUN_METADATA

KEYS = BenchKeys("rig-7")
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
        out.append((KEYS.sample, BenchSample(i, stamp, stamp + 7, x + 1e-7, 2.5e6, 2.4e6,
                                             0.1 * i, i % 256, 1)))
        out.append((KEYS.state, ControllerState(
            i, stamp, x, 0.02 * np.cos(i / 50.0), x, 0.0, 1e-9, 1e-7, 0.0, float("nan"),
            0.0, 1e6 + i, 2e3, 1e3, 3.0, 0.1, 12.5, 3)))
        out.append((KEYS.truth, SimTruth(stamp, x, 0.0, 1e-6, 5.0, 6.0, *[float(i)] * 9)))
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


def official(path: Path) -> dict[str, pd.DataFrame]:
    """Tables through mcap's own reader and the codecs' decode."""
    rows = {n: [] for n in NAMES.values()}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if channel.topic in CODECS:
                rows[NAMES[channel.topic]].append(CODECS[channel.topic].decode(message.data))
    by_name = {NAMES[k]: c for k, c in CODECS.items()}
    return {n: pd.DataFrame.from_records(r, columns=list(by_name[n].cls._fields))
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
        assert tuple(rec[f] for f in codec.cls._fields) == pytest.approx(tuple(msg),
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


def chunk_spans(path: Path) -> list[tuple[int, int]]:
    """(offset, length) of each Chunk record, from the file's summary."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return sorted((c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes)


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


def test_corrupt_chunk_keeps_what_precedes_it(tmp_path, good):
    chunks = chunk_spans(good)
    raw = bytearray(good.read_bytes())
    start, length = chunks[2]
    raw[start + length - 20] ^= 0xFF  # inside the compressed records
    path = tmp_path / "corrupt.mcap"
    path.write_bytes(bytes(raw))
    run = read_run(path)
    assert len(run.warnings) == 1 and f"damaged at byte {start} " in run.warnings[0]
    assert str(path) in run.warnings[0]
    ref = official(good)
    assert 0 < len(run.tables["sample"]) < len(ref["sample"])
    is_prefix(run.tables["sample"], ref["sample"])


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
    chunks = chunk_spans(good)
    raw = bytearray(good.read_bytes())
    start, _ = chunks[2]
    raw[start + 9 + 24] ^= 0x01  # the stored CRC: the records still decompress
    path = tmp_path / "crc.mcap"
    path.write_bytes(bytes(raw))
    ref = official(good)
    run = read_run(path, validate_crcs=False)
    assert run.warnings == []
    assert_same(run.tables["sample"], ref["sample"])
    run = read_run(path)
    assert len(run.warnings) == 1 and "CRC" in run.warnings[0]
    assert f"damaged at byte {start} " in run.warnings[0]
    assert 0 < len(run.tables["sample"]) < len(ref["sample"])
    is_prefix(run.tables["sample"], ref["sample"])


@pytest.mark.parametrize("damage", [None, "corrupt", "truncated"])
def test_chunks_in_many_batches_stay_in_file_order(tmp_path, good, monkeypatch, damage):
    monkeypatch.setattr(archive, "_BATCH", 1)  # a batch per chunk, the fewest ahead
    monkeypatch.setattr(archive, "_AHEAD", 1)
    chunks = chunk_spans(good)
    start, length = chunks[len(chunks) // 2]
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


finite_or_not = st.floats(allow_nan=True, allow_infinity=True, width=64)
u64 = st.integers(0, 2 ** 64 - 1)
samples = st.lists(st.builds(BenchSample, u64, u64, u64, finite_or_not, finite_or_not,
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
