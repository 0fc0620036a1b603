"""Finishing an MCAP file written by mcap's Python ``Writer`` without empty summary groups.

mcap's ``Writer.finish()`` (1.6.0) writes a Summary Offset record for every group it indexes,
also for a group with no record: a file without attachments gets a Summary Offset for an
attachment-index group of length 0. The MCAP spec's Summary Offset points at a group of
records; ``pymcap-cli doctor`` reports one that points at none as an error
(``SUMMARY_OFFSET_WITHOUT_GROUP``). :func:`finish` lets the writer finish, then rewrites the
file's tail without those records: the Summary Offset section, the Footer (its summary CRC
recomputed, as the writer computes it) and the closing magic. Nothing before the Summary
Offset section is touched, so every other record keeps its offset.
"""

from __future__ import annotations

import io
import struct
import zlib
from typing import IO

from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.records import Footer, SummaryOffset
from mcap.writer import MCAP0_MAGIC, Writer

_RECORD_HEADER = struct.Struct("<BQ")  # opcode, record length (bytes)
_FOOTER_BODY = 8 + 8 + 4  # summary start, summary offset start, summary CRC
_FOOTER_SIZE = _RECORD_HEADER.size + _FOOTER_BODY


def finish(writer: Writer, out: IO[bytes]) -> None:
    """``writer.finish()``, then drop the Summary Offsets of empty groups from ``out`` (the
    writer's seekable, readable stream, positioned at the end of what it wrote)."""
    writer.finish()
    out.flush()
    drop_empty_summary_offsets(out)


def drop_empty_summary_offsets(out: IO[bytes]) -> int:
    """Rewrite the tail of the complete MCAP file ``out`` without its Summary Offset records of
    length 0; returns how many were dropped. ``ValueError`` if the file does not end in a
    Footer and the magic."""
    end = out.seek(0, io.SEEK_END)
    footer_at = end - len(MCAP0_MAGIC) - _FOOTER_SIZE
    if footer_at < 0:
        raise ValueError("not a complete MCAP file: too short for a footer")
    out.seek(footer_at)
    tail = out.read(_FOOTER_SIZE + len(MCAP0_MAGIC))
    opcode, length = _RECORD_HEADER.unpack_from(tail)
    if (opcode != Opcode.FOOTER or length != _FOOTER_BODY
            or tail[_FOOTER_SIZE:] != MCAP0_MAGIC):
        raise ValueError("not a complete MCAP file: no footer before the closing magic")
    footer = Footer.read(ReadDataStream(io.BytesIO(tail[_RECORD_HEADER.size:_FOOTER_SIZE])))
    if not footer.summary_offset_start:
        return 0
    out.seek(footer.summary_offset_start)
    offsets = _summary_offsets(out.read(footer_at - footer.summary_offset_start))
    kept = [o for o in offsets if o.group_length > 0]
    if len(kept) == len(offsets):
        return 0
    builder = RecordBuilder()
    for offset in kept:
        offset.write(builder)
    kept_bytes = builder.end()
    out.seek(footer.summary_start)
    summary = out.read(footer.summary_offset_start - footer.summary_start) + kept_bytes
    offset_start = footer.summary_offset_start if kept else 0
    crc = zlib.crc32(summary)  # what Writer.finish() covers: the summary and the footer's head
    crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, _FOOTER_BODY, footer.summary_start,
                                 offset_start), crc)
    Footer(summary_start=footer.summary_start, summary_offset_start=offset_start,
           summary_crc=crc).write(builder)
    out.seek(footer.summary_offset_start)
    out.write(kept_bytes + builder.end() + MCAP0_MAGIC)
    out.truncate()
    out.flush()
    return len(offsets) - len(kept)


def _summary_offsets(data: bytes) -> list[SummaryOffset]:
    """The Summary Offset records that make up ``data``."""
    offsets, at = [], 0
    while at < len(data):
        opcode, length = _RECORD_HEADER.unpack_from(data, at)
        body = data[at + _RECORD_HEADER.size: at + _RECORD_HEADER.size + length]
        if opcode != Opcode.SUMMARY_OFFSET or len(body) != length:
            raise ValueError(f"not a Summary Offset record at {at} of the offset section")
        offsets.append(SummaryOffset.read(ReadDataStream(io.BytesIO(body))))
        at += _RECORD_HEADER.size + length
    return offsets
