"""analysis.archive on damaged files: truncated, corrupt or flipped bytes anywhere, a lost
framing, bad chunk CRCs, not an MCAP file; what is lost is at most the chunk that holds the
damage, checked against the official reader on the intact file."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType

from valvebench.analysis import _reader
from valvebench.analysis.archive import ArchiveError, read_run
from valvebench.daq.recorder import ArchiveWriter, WriterOptions
from valvebench.daq.wire import SAMPLE

from .archive_files import CODECS, DESCRIPTOR, KEYS, assert_same, messages, official, write_archive

pytestmark = pytest.mark.usefixtures("copy_path")  # each test by index and by the kernel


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
