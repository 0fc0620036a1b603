"""Rewrite MCAP archives that a crash cut short (no summary, no index: mcap's default
``make_reader()`` finds no messages in them) or that are damaged into complete, indexed files,
keeping every schema, channel, metadata record, attachment and message that can still be read,
and saying what could not (``valvebench recover``, :mod:`valvebench.analysis.recover`).

Like ``mcap recover``: the data section is read record by record (:func:`._mcap.data_section`,
the framing of :mod:`valvebench.analysis.archive`'s reader): a damaged chunk or attachment is left out
and reading goes on; the rest of a file cut mid-record is lost. Chunk CRCs are always
checked. The output is written by mcap's own ``Writer`` (zstd, the recorder's chunk size),
with the input's header (profile, library), ids renumbered as the writer assigns them, log
and publish times and sequence numbers as they were, and one more metadata record,
``valvebench.recovery``, naming the source and what was lost.

Errors: :class:`valvebench.analysis.archive.ArchiveError` (a ``ValueError``) for a file that is not MCAP
or an output that would overwrite a file without ``--force``; nothing is written then.
"""

from __future__ import annotations

import io
import json
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.records import Attachment, Channel, Header, Metadata, Schema
from mcap.writer import CompressionType, Writer

from valvebench.daq.recorder.summary import finish as finish_file
from valvebench.daq.recorder.writer import WriterOptions

from . import _mcap as m
from .archive import ArchiveError, Gap, open_archive

RECOVERY_METADATA = "valvebench.recovery"
_PARSE_ERRORS = (ValueError, struct.error, IndexError, EOFError, UnicodeDecodeError)
_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_KEEP = (m.OP_HEADER, m.OP_SCHEMA, m.OP_CHANNEL, m.OP_MESSAGE, m.OP_CHUNK, m.OP_ATTACHMENT,
         m.OP_METADATA)


@dataclass
class Recovery:
    """What :func:`recover` kept of ``source`` in ``target`` and what it lost (``gaps``:
    damage in file order; ``orphans``: messages on a channel whose definition was lost)."""

    source: Path
    target: Path
    messages: int = 0
    schemas: int = 0
    channels: int = 0
    metadata: int = 0
    attachments: int = 0
    gaps: list[Gap] = field(default_factory=list)
    orphans: int = 0
    complete: bool = False  # the source had its Data End record (it was not cut short)

    def describe(self) -> str:
        kept = (f"{self.source} -> {self.target}: {self.messages} messages on "
                f"{self.channels} channel(s), {self.schemas} schema(s), {self.metadata} "
                f"metadata, {self.attachments} attachment(s)")
        lost = [g.describe() for g in self.gaps]
        if self.orphans:
            lost.append(f"{self.orphans} message(s) on channels whose definition was lost")
        return kept + ("; lost: " + "; ".join(lost) if lost else "; nothing lost")


class _Rewriter:
    """The records of one source file → an mcap ``Writer``, ids mapped to the writer's."""

    def __init__(self, writer: Writer, report: Recovery):
        self.writer, self.report = writer, report
        self.schemas: dict[int, int] = {}  # source schema id -> written id
        self.channels: dict[int, int] = {}
        self.started = False

    def top(self, op: int, offset: int, body: bytes) -> None:
        """One top-level record of the data section."""
        if op == m.OP_CHUNK:
            self.chunk(offset, body)
        elif op in _KEEP:
            self.record(op, body, offset)

    def chunk(self, offset: int, body: bytes) -> None:
        try:
            records = m.decompress(body, validate_crc=True)
            for op, inner in m.chunk_records(records):
                self.record(op, inner, offset)
        except (m.Damage, ValueError) as err:
            reason = err.reason if isinstance(err, m.Damage) else str(err)
            self.report.gaps.append(Gap(offset, reason, "chunk",
                                        *(m.chunk_times(body) or (None, None))))

    def record(self, op: int, body, offset: int) -> None:
        try:
            if op == m.OP_MESSAGE:  # the bulk: parsed here, not through mcap's records
                cid, seq, log_time, publish_time = _MESSAGE.unpack_from(body)
                self.message(cid, seq, log_time, publish_time, bytes(body[_MESSAGE.size:]))
                return
            stream = ReadDataStream(io.BytesIO(body))
            if op == m.OP_SCHEMA:
                self.schema(Schema.read(stream))
            elif op == m.OP_CHANNEL:
                self.channel(Channel.read(stream))
            elif op == m.OP_METADATA:
                record = Metadata.read(stream)
                self.start()
                self.writer.add_metadata(record.name, record.metadata)
                self.report.metadata += 1
            elif op == m.OP_ATTACHMENT:
                self.attachment(Attachment.read(stream), bytes(body))
            elif op == m.OP_HEADER:
                self.start(Header.read(stream))
        except m.Damage as damage:
            self.report.gaps.append(Gap(offset, damage.reason, "record"))
        except _PARSE_ERRORS as err:
            raise m.Damage(offset, f"malformed record (opcode 0x{op:02x}): {err}") from err

    def define(self, definitions: list[tuple[int, bytes]]) -> None:
        """Schema and Channel records of the source's summary (one that does not parse is
        left out: the data section may still define it)."""
        for op, body in definitions:
            try:
                self.record(op, body, 0)
            except m.Damage:
                pass

    def start(self, header: Header | None = None) -> None:
        if not self.started:
            self.started = True
            self.writer.start(header.profile if header else "",
                              header.library if header else "valvebench recover")

    def schema(self, s: Schema) -> None:
        if s.id not in self.schemas:
            self.start()
            self.schemas[s.id] = self.writer.register_schema(s.name, s.encoding, s.data)
            self.report.schemas += 1

    def channel(self, c: Channel) -> None:
        if c.id not in self.channels:
            self.start()
            self.channels[c.id] = self.writer.register_channel(
                c.topic, c.message_encoding, self.schemas.get(c.schema_id, 0), c.metadata)
            self.report.channels += 1

    def message(self, channel_id: int, sequence: int, log_time: int, publish_time: int,
                data: bytes) -> None:
        cid = self.channels.get(channel_id)
        if cid is None:
            self.report.orphans += 1
            return
        self.writer.add_message(cid, log_time, data, publish_time, sequence)
        self.report.messages += 1

    def attachment(self, a: Attachment, body: bytes) -> None:
        crc = int.from_bytes(body[-4:], "little")
        if crc and zlib.crc32(body[:-4]) != crc:
            raise m.Damage(0, f"attachment {a.name!r}: CRC mismatch")
        self.start()
        self.writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        self.report.attachments += 1


def recover(source: str | os.PathLike, target: str | os.PathLike,
            force: bool = False) -> Recovery:
    """Rewrite ``source`` as ``target`` (they may be the same path: in place); the file is
    written beside ``target`` and renamed over it when complete."""
    source, target = Path(source), Path(target)
    if target.exists() and not force and target != source:
        raise ArchiveError(f"{target} exists; remove it, choose another --out or use --force")
    report = Recovery(source, target)
    temp = target.with_name(f".{target.name}.recovering")
    try:
        with open_archive(str(source)) as f, open(temp, "w+b") as out:
            _rewrite(f, out, report)
        os.replace(temp, target)
    finally:
        temp.unlink(missing_ok=True)
    return report


def _rewrite(f, out, report: Recovery) -> None:
    opts = WriterOptions()
    writer = Writer(out, chunk_size=opts.chunk_size, compression=CompressionType.ZSTD)
    rewriter = _Rewriter(writer, report)
    size = os.fstat(f.fileno()).st_size
    summary = m.read_summary(f, size)
    pending = summary.definitions  # first: a damaged chunk may have defined them
    for item in m.data_section(f, size, summary, _KEEP):
        if isinstance(item, m.Damage):
            report.gaps.append(Gap.of(item))
            continue
        if item[0] != m.OP_HEADER:
            rewriter.define(pending)
            pending = []
        report.complete |= item[0] == m.OP_DATA_END
        try:
            rewriter.top(*item)
        except m.Damage as damage:  # a top-level record that does not parse: skip it
            report.gaps.append(Gap(damage.offset, damage.reason, "record"))
    rewriter.define(pending)
    rewriter.start()
    writer.add_metadata(RECOVERY_METADATA, _provenance(report))
    finish_file(writer, out)  # the summary without mcap's empty groups


def _provenance(report: Recovery) -> dict[str, str]:
    lost: list[Any] = [g.describe() for g in report.gaps]
    return {"source": report.source.name, "complete": json.dumps(report.complete),
            "lost": json.dumps(lost), "orphan_messages": str(report.orphans)}
