"""Read a run's MCAP archive (layout: :mod:`valvebench.daq.wire.archive`) into tables, streaming.

:func:`read_run` reads a file whole, :func:`stream_run` a window at a time (how:
:mod:`._reader`); :func:`peek_metadata` and :func:`message_counts` read only its summary and
metadata.

Errors::

    ValueError
     └── ArchiveError      the file cannot be opened or is not an MCAP file

A damaged file (truncated, corrupt chunk, garbage record) is not an error. A damaged chunk
is skipped and reading goes on with the next record: chunks are independent, so one flipped
byte loses one chunk. Where the framing itself is lost (a damaged record length), reading
resumes at the next chunk the summary's Chunk Index lists, if the file has a sound summary,
else it stops there; a chunk whose own record header is damaged is read where the index puts
it. ``RunArchive.damage`` lists each gap (:class:`Gap`) and
``RunArchive.warnings`` says the same in words. Record types this reader does not know are
skipped, as the MCAP spec requires (counted in ``RunArchive.unknown_records``).
"""

from __future__ import annotations

import copy
import functools
import os
from collections import Counter
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np
import pandas as pd

from valvebench.daq.wire import COMMAND, EVENT, LEGACY, SAMPLE, STATE, TRUTH, BenchKeys, Codec
from valvebench.daq.wire.archive import RECORDER_METADATA, RUN_METADATA
from valvebench.daq.wire.cdr import DEFINITION_SEPARATOR
from valvebench.daq.wire.keys import PREFIX

from . import _mcap as m

if TYPE_CHECKING:
    from ._reader import Reader

CODECS: dict[str, Codec] = {"sample": SAMPLE, "state": STATE, "truth": TRUTH,
                            "command": COMMAND, "event": EVENT}
DEFAULT_CHANNELS = ("sample", "state", "truth", "event")
_NUMPY = {"bool": "?", "uint8": "u1", "uint16": "<u2", "uint32": "<u4", "uint64": "<u8",
          "int32": "<i4", "int64": "<i8", "float64": "<f8"}
WINDOW_ROWS = 1 << 18  # messages per channel in a window of :func:`stream_run` (~4 min at 1 kHz)


class ArchiveError(ValueError):
    """A file that cannot be read as an MCAP archive at all."""


@dataclass(frozen=True)
class Gap:
    """Damage at byte ``offset`` (``reason``) and what it cost: ``"chunk"`` (that chunk's
    messages, logged from ``start_ns`` to ``end_ns`` if its header says), ``"record"`` (one
    record outside the chunks), ``"header"`` (nothing yet: a chunk's record header, the
    chunk read where the summary's index puts it; its own damage would be a second gap),
    ``"resync"`` (the bytes up to ``resumed_at``, the next indexed chunk) or ``"rest"`` (the
    rest of the file: nothing to resume at)."""

    offset: int
    reason: str
    lost: str
    start_ns: int | None = None
    end_ns: int | None = None
    resumed_at: int | None = None

    @classmethod
    def of(cls, damage: m.Damage) -> "Gap":
        """The gap that :func:`._mcap.data_section`'s ``damage`` leaves."""
        if damage.chunk is not None:
            return cls(damage.offset, damage.reason, "header", *damage.chunk[2:])
        return cls(damage.offset, damage.reason, "rest" if damage.resume is None else "resync",
                   resumed_at=damage.resume)

    def describe(self) -> str:
        text = f"damaged at byte {self.offset} ({self.reason}); "
        if self.lost == "chunk":
            when = (f", messages logged {self.start_ns}–{self.end_ns} ns lost"
                    if self.start_ns is not None else "")
            return text + f"chunk skipped{when}"
        if self.lost == "record":
            return text + "record skipped"
        if self.lost == "header":
            return text + "chunk read where the summary's index puts it"
        if self.lost == "resync":
            return text + f"resumed at the next indexed chunk, byte {self.resumed_at}"
        return text + "read up to there"


@dataclass
class RunArchive:
    """The tables of one archive file: ``tables[name]`` has the wire field names as columns
    (:attr:`~valvebench.daq.wire.Codec.columns`: a nested field's members as ``stamp.sec``,
    ``stamp.nanosec``; uint64 fields as int64 when every value fits), one row per message in
    file order. A field the recorded wire version lacks is a column of NaN (float64)."""

    path: str
    tables: dict[str, pd.DataFrame]
    descriptor: dict[str, Any]
    warnings: list[str] = field(default_factory=list)
    recorder: dict[str, Any] = field(default_factory=dict)  # "valvebench.recorder" metadata
    bench_id: str | None = None
    damage: list[Gap] = field(default_factory=list)  # in file order
    unknown_records: dict[int, int] = field(default_factory=dict)  # opcode -> records skipped

    @property
    def damaged_chunks(self) -> int:
        """Chunks skipped as damaged."""
        return sum(g.lost == "chunk" for g in self.damage)


def record_dtype(codec: Codec) -> np.dtype:
    """The numpy dtype of the fixed part of ``codec``'s CDR payload: the 4-byte header
    (``_header``), ``version``, then each field (a nested one's members: ``stamp.sec``…)
    aligned to its size after the header."""
    fields = [f for f in codec.flat_fields if f[1] != "string"]
    names, formats, offsets, offset = ["_header", "version"], ["<u4", "u1"], [0, 4], 1
    for name, kind in fields:
        size = np.dtype(_NUMPY[kind]).itemsize
        offset += -offset % size
        names.append(name)
        formats.append(_NUMPY[kind])
        offsets.append(4 + offset)
        offset += size
    return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                     "itemsize": 4 + offset})


def read_run(path: str | os.PathLike, channels: Sequence[str] = DEFAULT_CHANNELS,
             fields: Mapping[str, Sequence[str]] | None = None,
             validate_crcs: bool = True) -> RunArchive:
    """Read the ``channels`` (``sample``, ``state``, ``truth``, ``event``, ``command``) of
    the archive at ``path``; ``fields[name]`` limits that table to those wire fields (default:
    all); ``validate_crcs=False`` skips the CRC of compressed chunks (faster, as mcap's own
    reader does by default; see :func:`._mcap.decompress`). :class:`ArchiveError` if the file is not MCAP; damage
    becomes a warning."""
    _check_channels(channels)
    from ._reader import Reader  # (it imports this module's layout)

    return Reader(os.fspath(path), tuple(channels), dict(fields or {}), validate_crcs).read()


def stream_run(path: str | os.PathLike, channels: Sequence[str] = DEFAULT_CHANNELS,
               fields: Mapping[str, Sequence[str]] | None = None, validate_crcs: bool = True,
               window_rows: int | None = None) -> Reader:
    """:func:`read_run` a window at a time: ``reader.windows()`` yields the tables of about
    ``window_rows`` (default :data:`WINDOW_ROWS`) messages per channel (the events whole,
    with the last window), then ``reader.archive({})`` has the file's descriptor, warnings
    and damage. Memory holds a few windows, whatever the file's length."""
    from ._reader import Reader

    _check_channels(channels)
    return Reader(os.fspath(path), tuple(channels), dict(fields or {}), validate_crcs,
                  window_rows or WINDOW_ROWS)


def message_counts(path: str | os.PathLike) -> dict[str, int] | None:
    """Messages per table name (``sample``, ``state``, …) that the summary of the archive
    at ``path`` counts; None if it has no sound summary (an unfinished recording)."""
    summary = summary_of(os.fspath(path))
    if not summary.counts:
        return None
    out: Counter[str] = Counter()
    for op, body in summary.definitions:
        if op == m.OP_CHANNEL:
            cid, _, topic, _ = m.channel(body)
            name = _table_of(topic)
            if name is not None:
                out[name] += summary.counts.get(cid, 0)
    return dict(out)


def summary_of(path: str) -> m.Summary:
    """The summary of the file at ``path`` (:func:`._mcap.read_summary`), read once while
    the file is unchanged (the batch asks for it to group runs, to size their analysis and to
    read them)."""
    return _summary_of(path, *_version(path))


def _version(path: str) -> tuple[int, int]:
    """(size, mtime in ns) of the file at ``path``: what keys the caches of its summary."""
    try:
        st = os.stat(path)
    except OSError as err:
        raise ArchiveError(f"{path}: cannot open ({err.strerror})") from err
    return st.st_size, st.st_mtime_ns


@functools.lru_cache(maxsize=16)
def _summary_of(path: str, size: int, mtime_ns: int) -> m.Summary:
    with open_archive(path) as f:
        return m.read_summary(f, size)


def _table_of(topic: str) -> str | None:
    """The table (``sample``, ``state``, …) whose messages a topic carries, if any."""
    keys = keys_of(topic)
    return None if keys is None else next((n for n in CODECS if getattr(keys, n) == topic),
                                          None)


def keys_of(topic: str) -> BenchKeys | None:
    """The keys of the bench a topic is of (``valvebench/<bench>/…``), if it is one."""
    parts = topic.split("/")
    if len(parts) < 3 or parts[0] != PREFIX:
        return None
    try:
        return BenchKeys(parts[1])
    except ValueError:
        return None


def _check_channels(channels: Sequence[str]) -> None:
    for name in channels:
        if name not in CODECS:
            raise ValueError(f"unknown channel {name!r}; expected one of {', '.join(CODECS)}")


def peek_metadata(path: str | os.PathLike) -> tuple[dict[str, Any], dict[str, Any], int]:
    """(run descriptor, recorder metadata, first chunk's start time in ns) of ``path``, from
    its Metadata records, seeking over everything else; ({}, {}, 0) where absent. Read once
    while the file is unchanged (a copy each call)."""
    path = os.fspath(path)
    return copy.deepcopy(_peek(path, *_version(path)))


@functools.lru_cache(maxsize=64)
def _peek(path: str, size: int, mtime_ns: int) -> tuple[dict[str, Any], dict[str, Any], int]:
    run: dict[str, Any] = {}
    rec: dict[str, Any] = {}
    start = 0
    summary = summary_of(path)
    with open_archive(path) as f:
        if summary.metadata and summary.chunks:  # the summary's index: no walk
            for offset, length in summary.metadata:
                f.seek(offset)
                record = f.read(length)
                if len(record) == length and record[0] == m.OP_METADATA:
                    name, meta = m.metadata(record[9:])
                    run = m.descriptor(meta) if name == RUN_METADATA else run
                    rec = m.descriptor(meta) if name == RECORDER_METADATA else rec
            return run, rec, summary.chunks[0][2]
        try:
            for op, offset, body in m.records(f, os.fstat(f.fileno()).st_size,
                                              keep=(m.OP_METADATA,)):
                if op == m.OP_CHUNK and not start:
                    f.seek(offset + 9)
                    start = int.from_bytes(f.read(8), "little")
                elif op == m.OP_METADATA:
                    name, meta = m.metadata(body)
                    run = m.descriptor(meta) if name == RUN_METADATA else run
                    rec = m.descriptor(meta) if name == RECORDER_METADATA else rec
                elif op == m.OP_DATA_END:
                    break
        except m.Damage:
            pass
    return run, rec, start


def open_archive(path: str):
    """``path`` opened for reading, past its magic; :class:`ArchiveError` if it cannot be
    opened or is not MCAP."""
    try:
        f = open(path, "rb")
    except OSError as err:
        raise ArchiveError(f"{path}: cannot open ({err.strerror})") from err
    if f.read(8) != m.MAGIC:
        f.close()
        raise ArchiveError(f"{path} is not an MCAP file")
    return f


def schema_fields(data: bytes) -> tuple[str, ...]:
    """The field names of a ros2msg schema text (``type name  # comment`` lines) up to the
    definitions of the nested types, if any (the
    :data:`~valvebench.daq.wire.cdr.DEFINITION_SEPARATOR` line)."""
    names = []
    for line in data.decode(errors="replace").splitlines():
        if line.strip() == DEFINITION_SEPARATOR:
            break
        words = line.split("#", 1)[0].split()
        if len(words) >= 2 and "=" not in words[1]:
            names.append(words[1])
    return tuple(names)


def recorded_codec(codec: Codec, schema_data: bytes) -> Codec:
    """The codec of the wire version an archive's schema describes: ``codec`` itself, or one of
    its older versions (daq.wire.LEGACY) whose fields the schema lists; else ``codec`` (its
    messages are then counted as of another version)."""
    recorded = schema_fields(schema_data)
    for c in (codec, *LEGACY.get(codec.schema_name, ())):
        if recorded == ("version", *c.cls._fields):
            return c
    return codec
