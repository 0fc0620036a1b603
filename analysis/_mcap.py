"""The MCAP record layer of :mod:`valvebench.analysis.archive`: top-level records, the summary, chunks
(the numba kernel that walks a decompressed chunk is :mod:`._kernel`).

MCAP (https://mcap.dev/spec): magic, then records of opcode (u8) + body length (u64 LE) +
body; a Chunk body holds message start/end times, uncompressed size and CRC, the
compression name and the (compressed) records; a Message body is channel id (u16),
sequence (u32), log time and publish time (u64), then the payload. Record types this reader
does not know (opcodes 0x01–0x7F reserved for later MCAP versions, 0x80–0xFF for extensions)
are skipped by their length, as the spec requires; only opcode 0x00 is invalid.
"""

from __future__ import annotations

import json
import struct
import threading
import zlib
from bisect import bisect_right
from dataclasses import dataclass, field
from typing import Any, Iterable, Iterator, Mapping

import lz4.frame
import numpy as np
import zstandard

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
OP_CHUNK, OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT = 0x06, 0x07, 0x08, 0x09
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX = 0x0B, 0x0C, 0x0D
OP_DATA_END = 0x0F
MESSAGE_INDEXES = 0x107  # not an opcode: the Message Index records after a chunk, read as one
KNOWN = frozenset(range(0x01, 0x10))  # the record types of MCAP version 0
MESSAGE_HEAD = 2 + 4 + 8 + 8  # channel id, sequence, log time, publish time
CHUNK_HEAD = 8 + 8 + 8 + 4 + 4 + 8  # times, records size and CRC, compression, records length


class Damage(Exception):
    """The file is damaged at byte ``offset``. :func:`data_section` sets ``chunk`` (the
    Chunk Index entry of the chunk whose record header is damaged: it is read by the index)
    or ``resume`` (the offset reading resumes at, None if nothing follows)."""

    def __init__(self, offset: int, reason: str,
                 chunk: tuple[int, int, int, int] | None = None):
        super().__init__(reason)
        self.offset, self.reason, self.chunk = offset, reason, chunk
        self.resume: int | None = None


def records(f, size: int, keep: Iterable[int],
            skip: Mapping[int, int] | None = None) -> Iterable[tuple[int, int, Any]]:
    """Top-level records from ``f``'s position: (opcode, offset, body bytes if opcode in
    ``keep`` else body length). Raises :class:`Damage` at a truncated or invalid record.
    ``skip[offset]`` bytes after the record at ``offset`` (a chunk's message indexes, which
    the summary sizes) are passed over unread, or if :data:`MESSAGE_INDEXES` is in ``keep``
    read as one item (MESSAGE_INDEXES, their offset, their records)."""
    keep = frozenset(keep)
    skip = skip or {}
    offset = f.tell()
    while True:
        head = f.read(9)
        if not head:
            raise Damage(offset, "file ends without a footer")
        if len(head) < 9:
            raise Damage(offset, "truncated record header")
        op, length = head[0], int.from_bytes(head[1:], "little")
        if op == 0:
            raise Damage(offset, "invalid opcode 0x00")
        if length > size - offset - 9:
            raise Damage(offset, f"truncated record (opcode 0x{op:02x}, {length} bytes, "
                                 f"{size - offset - 9} left)")
        passed = skip.get(offset, 0)
        if op in keep:
            yield op, offset, f.read(length)
            if passed and MESSAGE_INDEXES in keep:
                yield MESSAGE_INDEXES, offset + 9 + length, f.read(passed)
            elif passed:
                f.seek(offset + 9 + length + passed)
        else:
            yield op, offset, length
            f.seek(offset + 9 + length + passed)
        if op == OP_FOOTER:
            if f.read(8) != MAGIC:
                raise Damage(offset + 9 + length, "no closing magic after the footer")
            return
        offset += 9 + length + passed


@dataclass
class Summary:
    """What a sound summary section says: messages per channel id (Statistics), the Schema
    and Channel records it repeats (so that a damaged chunk that defined them costs no later
    messages), and the (offset, record length with its 9-byte head, start and end log time)
    of each chunk (Chunk Index). Empty without a sound summary."""

    counts: dict[int, int] = field(default_factory=dict)
    chunks: list[tuple[int, int, int, int]] = field(default_factory=list)
    definitions: list[tuple[int, bytes]] = field(default_factory=list)  # Schema, Channel
    indexes: dict[int, int] = field(default_factory=dict)  # chunk offset -> its message
    # indexes' bytes (they follow it)
    metadata: list[tuple[int, int]] = field(default_factory=list)  # (offset, record length)

    def chunk_at(self, offset: int) -> tuple[int, int, int, int] | None:
        """The indexed chunk starting at ``offset``."""
        i = bisect_right(self.chunks, (offset, 1 << 64)) - 1
        return self.chunks[i] if i >= 0 and self.chunks[i][0] == offset else None

    def inside_chunk(self, offset: int) -> bool:
        """Whether ``offset`` lies within an indexed chunk but not at its start (a record
        boundary there means the framing was lost)."""
        i = bisect_right(self.chunks, (offset, 1 << 64)) - 1
        return i >= 0 and self.chunks[i][0] < offset < self.chunks[i][0] + self.chunks[i][1]

    def next_chunk(self, offset: int) -> int | None:
        """The offset of the first indexed chunk after ``offset``."""
        i = bisect_right(self.chunks, (offset, 1 << 64))
        return self.chunks[i][0] if i < len(self.chunks) else None


def read_summary(f, size: int) -> Summary:
    """The :class:`Summary` of the file ``f`` (an empty one unless the footer and the whole
    summary section parse and the footer's summary CRC, if it has one, matches: a damaged
    index must not mislead the reader); leaves ``f`` just after the leading magic."""
    out = Summary()
    try:
        f.seek(size - 8 - 29)
        tail = f.read(37)
        start, crc = int.from_bytes(tail[9:17], "little"), int.from_bytes(tail[25:29], "little")
        if tail[-8:] == MAGIC and tail[0] == OP_FOOTER and 8 < start < size:
            f.seek(start)
            if crc and zlib.crc32(f.read(size - 8 - 4 - start)) != crc:
                raise ValueError("summary CRC mismatch")
            f.seek(start)
            keep = (OP_SCHEMA, OP_CHANNEL, OP_STATISTICS, OP_CHUNK_INDEX, OP_METADATA_INDEX)
            for op, _, body in records(f, size, keep):
                if op in (OP_SCHEMA, OP_CHANNEL):
                    out.definitions.append((op, body))
                elif op == OP_STATISTICS:
                    n = int.from_bytes(body[42:46], "little")
                    for pos in range(46, 46 + n, 10):
                        cid, count = struct.unpack_from("<HQ", body, pos)
                        out.counts[cid] = count
                elif op == OP_METADATA_INDEX:
                    out.metadata.append(struct.unpack_from("<QQ", body))
                elif op == OP_CHUNK_INDEX:
                    start, end, offset, length = struct.unpack_from("<QQQQ", body)
                    out.chunks.append((offset, length, start, end))
                    at = 36 + int.from_bytes(body[32:36], "little")  # past the offsets map
                    out.indexes[offset] = int.from_bytes(body[at:at + 8], "little")
            out.chunks.sort()
            out.definitions.sort(key=lambda d: d[0])  # schemas before channels
    except (Damage, OSError, ValueError, struct.error):
        out = Summary()
    f.seek(8)
    return out


def data_section(f, size: int, summary: Summary,
                 keep: Iterable[int]) -> Iterator[tuple[int, int, Any] | Damage]:
    """The top-level records of the data section from ``f``'s position, as :func:`records`
    gives them, up to and with Data End. Damage is yielded as a :class:`Damage`, and reading
    goes on where it can. A record whose header disagrees with the chunk that ``summary``
    indexes at its offset (opcode or length damaged, ``chunk`` set) is followed by that
    chunk's body, read where and as long as the index says (its CRC decides whether it is
    sound). Where the framing is lost otherwise (a truncated or invalid record, a record
    boundary inside an indexed chunk, a record that runs over one), reading resumes at the
    next indexed chunk
    (``resume``; None: the rest of the file is lost). The message indexes that ``summary``
    sizes are passed over unread unless :data:`MESSAGE_INDEXES` is in ``keep``."""
    pos: int | None = f.tell()
    while pos is not None:
        f.seek(pos)
        try:
            for op, offset, body in records(f, size, keep, summary.indexes):
                if op == MESSAGE_INDEXES:  # (the span the summary gives them)
                    yield op, offset, body
                    continue
                indexed = summary.chunk_at(offset)
                n = 9 + (body if isinstance(body, int) else len(body))
                if indexed is not None and (op != OP_CHUNK or n != indexed[1]):
                    raise Damage(offset, f"record header (opcode 0x{op:02x}, {n} bytes) "
                                         f"differs from the index's chunk of {indexed[1]}")
                if summary.inside_chunk(offset):
                    raise Damage(offset, "record boundary inside an indexed chunk")
                after = summary.next_chunk(offset)
                if after is not None and after < offset + n:
                    raise Damage(offset, f"record (opcode 0x{op:02x}, {n} bytes) runs over "
                                         f"the indexed chunk at byte {after}")
                yield op, offset, body
                if op == OP_DATA_END:
                    return
            return
        except Damage as damage:
            damage.chunk = summary.chunk_at(damage.offset)
            if damage.chunk is None:
                damage.resume = pos = summary.next_chunk(damage.offset)
                yield damage
                continue
            yield damage
            f.seek(damage.offset + 9)
            yield OP_CHUNK, damage.offset, f.read(damage.chunk[1] - 9)
            pos = damage.offset + damage.chunk[1]


def chunk_records(buf) -> Iterator[tuple[int, memoryview]]:
    """(opcode, body) of each record of a decompressed chunk; :class:`Damage` (offset: in
    the chunk) at one that does not fit."""
    view, pos = memoryview(buf).cast("B"), 0
    while pos < len(view):
        if pos + 9 > len(view):
            raise Damage(pos, f"malformed record at byte {pos} of the chunk")
        length = int.from_bytes(view[pos + 1:pos + 9], "little")
        if length > len(view) - pos - 9:
            raise Damage(pos, f"malformed record at byte {pos} of the chunk")
        yield view[pos], view[pos + 9:pos + 9 + length]
        pos += 9 + length


def split_records(buf) -> list[tuple[int, memoryview]] | None:
    """(opcode, body) of each record in ``buf``; None if they do not fill it exactly."""
    try:
        return [(int(op), body) for op, body in chunk_records(buf)]
    except Damage:
        return None


def chunk_times(body) -> tuple[int, int] | None:
    """(message start, end log time) a Chunk body's header announces, if it has one."""
    return struct.unpack_from("<QQ", body) if len(body) >= 16 else None


def string(buf, pos: int) -> tuple[str, int]:
    n = int.from_bytes(buf[pos:pos + 4], "little")
    return bytes(buf[pos + 4:pos + 4 + n]).decode(), pos + 4 + n


def string_map(buf, pos: int) -> tuple[dict[str, str], int]:
    end = pos + 4 + int.from_bytes(buf[pos:pos + 4], "little")
    out, pos = {}, pos + 4
    while pos < end:
        key, pos = string(buf, pos)
        out[key], pos = string(buf, pos)
    return out, end


def metadata(body) -> tuple[str, dict[str, str]]:
    name, pos = string(body, 0)
    return name, string_map(body, pos)[0]


def schema(body) -> tuple[int, str, str, bytes]:
    """(id, name, encoding, data) of a Schema record."""
    name, pos = string(body, 2)
    encoding, pos = string(body, pos)
    n = int.from_bytes(body[pos:pos + 4], "little")
    return int.from_bytes(body[:2], "little"), name, encoding, bytes(body[pos + 4:pos + 4 + n])


def channel(body) -> tuple[int, int, str, str]:
    """(id, schema id, topic, message encoding) of a Channel record."""
    cid, sid = struct.unpack_from("<HH", body)
    topic, pos = string(body, 4)
    return cid, sid, topic, string(body, pos)[0]


_local = threading.local()


def _zstd() -> zstandard.ZstdDecompressor:
    """This thread's decompressor (one may not be shared between threads)."""
    if not hasattr(_local, "zstd"):
        _local.zstd = zstandard.ZstdDecompressor()
    return _local.zstd


def uncompressed_size(body: bytes) -> int:
    """The records size (bytes) a Chunk body's header announces."""
    return int.from_bytes(body[16:24], "little")


def decompress(body: bytes, validate_crc: bool) -> np.ndarray:
    """The records of a Chunk body as uint8; :class:`ValueError` if they do not check out
    (short body, decompression error, size or CRC mismatch).

    The CRC32 of the records is always checked for uncompressed chunks, where it is the
    only check, and for compressed ones if ``validate_crc`` (the default of
    :func:`valvebench.analysis.archive.read_run`; mcap's own reader checks none by default). It costs
    as much CPU as zstd (~2 GB/s each: ~0.7 s for the 1.5 GB of records of the 1-hour
    benchmark archive, which still reads within its 3 s target). Without it, damaged
    compressed data almost always fails to decompress or to give the header's size, and
    :func:`walk` checks each payload's size, CDR header and version byte; but the zstd
    frames of mcap's Writer carry no checksum, so a flipped bit could pass.
    """
    if len(body) < CHUNK_HEAD:
        raise ValueError("chunk record shorter than its header")
    _, _, usize, crc = struct.unpack_from("<QQQI", body)
    compression, pos = string(body, 28)
    n = int.from_bytes(body[pos:pos + 8], "little")
    data = memoryview(body)[pos + 8:pos + 8 + n]
    if len(data) != n:
        raise ValueError("chunk records length exceeds the chunk")
    raw: bytes | memoryview
    try:
        if compression == "zstd":
            raw = _zstd().decompress(data, max_output_size=usize)
        elif compression == "lz4":
            raw = lz4.frame.decompress(data)
        elif compression == "":
            raw = data
        else:
            raise ValueError(f"unsupported compression {compression!r}")
    except (zstandard.ZstdError, RuntimeError) as err:
        raise ValueError(f"{compression} decompression failed: {err}") from err
    if len(raw) != usize:
        raise ValueError(f"chunk decompresses to {len(raw)} bytes, header says {usize}")
    if crc and (validate_crc or compression == "") and zlib.crc32(raw) != crc:
        raise ValueError("chunk CRC mismatch")
    return np.frombuffer(raw, np.uint8)


@dataclass
class Batch:
    """Chunks decompressed together: (chunk offset, its records or the error) of each, and
    when none is damaged ``records``, all of them end to end (the chunks' arrays are views
    of it; joined on the pool's thread, so that the reader's thread does not copy)."""

    chunks: list[tuple[int, np.ndarray | ValueError]]
    records: np.ndarray | None = None


def decompress_all(chunks: list[tuple[int, bytes]], validate_crc: bool,
                   join: bool = True) -> Batch:
    """:func:`decompress` of each (offset, Chunk body); a damaged one gives its error. With
    ``join``, the batch's records end to end too."""
    out: list[tuple[int, np.ndarray | ValueError]] = []
    for offset, body in chunks:
        try:
            out.append((offset, decompress(body, validate_crc)))
        except ValueError as err:
            out.append((offset, err))
    parts = [buf for _, buf in out if isinstance(buf, np.ndarray)]
    if len(parts) < len(out) or not parts or not join:
        return Batch(out)
    records = np.concatenate(parts) if len(parts) > 1 else parts[0]
    ends = np.cumsum([p.size for p in parts]).tolist()
    return Batch([(offset, records[end - part.size:end])
                  for (offset, _), part, end in zip(out, parts, ends)], records)


def descriptor(meta: Mapping[str, str]) -> dict[str, Any]:
    """A metadata string map whose non-string values are JSON-encoded, decoded."""
    out = {}
    for key, value in meta.items():
        try:
            out[key] = json.loads(value)
        except ValueError:
            out[key] = value
    return out

