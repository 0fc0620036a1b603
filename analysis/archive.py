"""Read a run's MCAP archive (layout: :mod:`daq.wire.archive`) into tables, streaming.

A 1-hour 1 kHz run is ~11 M messages; decoding them one by one in Python would take longer
than analysing them. So the file is read one top-level record at a time (:mod:`._mcap`):

* the Chunks are decompressed (zstd, lz4 or none) on a two-thread pool, in batches of
  ~1 MiB (a task per chunk cost more in thread hand-offs than it gained) a few batches
  ahead of the reader, so that only a few MiB of chunks are held at once. Their CRCs are
  checked unless the caller opts out for compressed ones (:func:`._mcap.decompress`);
* a numba kernel walks the chunk's records and copies the requested fields of every
  fixed-size payload straight into one column block per channel and field width, at the
  offsets of :func:`record_dtype` (the CDR layout of :mod:`daq.wire.cdr`), checking each
  payload's size (zero padding to 4 bytes allowed), CDR header and version byte as the
  codecs' ``decode`` does. Blocks are sized from the summary's message
  counts when there is a summary, else grown by doubling;
* everything else (schemas, channels, metadata, the JSON run descriptor, events, which
  carry a string) goes through Python and the codecs' own ``decode``: those are few.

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

import functools
import json
import os
from collections import Counter, deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Iterator, Mapping, Sequence

import numpy as np
import pandas as pd

from daq.wire import COMMAND, EVENT, LEGACY, SAMPLE, STATE, TRUTH, BenchKeys, Codec
from daq.wire.archive import RECORDER_METADATA, RUN_METADATA
from daq.wire.cdr import CDR_LE, MESSAGE_ENCODING, field_types
from daq.wire.keys import PREFIX

from . import _mcap as m

CODECS: dict[str, Codec] = {"sample": SAMPLE, "state": STATE, "truth": TRUTH,
                            "command": COMMAND, "event": EVENT}
DEFAULT_CHANNELS = ("sample", "state", "truth", "event")
_FIXED = tuple(n for n, c in CODECS.items() if not c.has_string)  # kernel slots, in order
_NUMPY = {"bool": "?", "uint8": "u1", "uint16": "<u2", "uint32": "<u4", "uint64": "<u8",
          "int64": "<i8", "float64": "<f8"}
_HEADER = int.from_bytes(CDR_LE, "little")  # the representation identifier
_BATCH = 1 << 20  # bytes of decompressed records per pool task
_AHEAD = 4  # batches being decompressed ahead of the reader
_THREADS = 2  # decompressing; the calling thread walks the chunks meanwhile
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
    (uint64 fields as int64 when every value fits), one row per message in file order."""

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
    (``_header``), ``version``, then each field aligned to its size after the header."""
    fields = [f for f in field_types(codec.cls) if f[1] != "string"]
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
    return _Reader(os.fspath(path), tuple(channels), dict(fields or {}), validate_crcs).read()


def stream_run(path: str | os.PathLike, channels: Sequence[str] = DEFAULT_CHANNELS,
               fields: Mapping[str, Sequence[str]] | None = None, validate_crcs: bool = True,
               window_rows: int | None = None) -> "_Reader":
    """:func:`read_run` a window at a time: ``reader.windows()`` yields the tables of about
    ``window_rows`` (default :data:`WINDOW_ROWS`) messages per channel (the events whole,
    with the last window), then ``reader.archive({})`` has the file's descriptor, warnings
    and damage. Memory holds a few windows, whatever the file's length."""
    _check_channels(channels)
    return _Reader(os.fspath(path), tuple(channels), dict(fields or {}), validate_crcs,
                   window_rows or WINDOW_ROWS)


def message_counts(path: str | os.PathLike) -> dict[str, int] | None:
    """Messages per table name (``sample``, ``state``, …) that the summary of the archive
    at ``path`` counts; None if it has no sound summary (an unfinished recording)."""
    summary = _summary(os.fspath(path))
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


def _summary(path: str) -> m.Summary:
    """The summary of the file at ``path`` (:func:`._mcap.read_summary`), read once while
    the file is unchanged (the batch asks for it to group runs and to size their analysis)."""
    try:
        st = os.stat(path)
    except OSError as err:
        raise ArchiveError(f"{path}: cannot open ({err.strerror})") from err
    return _summary_of(path, st.st_size, st.st_mtime_ns)


@functools.lru_cache(maxsize=16)
def _summary_of(path: str, size: int, mtime_ns: int) -> m.Summary:
    with open_archive(path) as f:
        return m.read_summary(f, size)


def _table_of(topic: str) -> str | None:
    """The table (``sample``, ``state``, …) whose messages a topic carries, if any."""
    keys = _keys_of(topic)
    return None if keys is None else next((n for n in CODECS if getattr(keys, n) == topic),
                                          None)


def _keys_of(topic: str) -> BenchKeys | None:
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
    its Metadata records, seeking over everything else; ({}, {}, 0) where absent."""
    run: dict[str, Any] = {}
    rec: dict[str, Any] = {}
    start = 0
    summary = _summary(os.fspath(path))
    with open_archive(os.fspath(path)) as f:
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


@dataclass
class _Channel:
    name: str  # "sample", … or "run" (the JSON run descriptor)
    topic: str
    codec: Codec | None
    fields: list[str]
    rows: list[tuple] = field(default_factory=list)  # decoded in Python (string payloads)
    bad: dict[str, int] = field(default_factory=dict)  # reason -> messages dropped


class _Chunks:
    """Chunk bodies decompressed on ``pool`` in batches of about :data:`_BATCH` bytes, at
    most :data:`_AHEAD` batches ahead of the reader; handed back in file order."""

    def __init__(self, pool: ThreadPoolExecutor, validate_crcs: bool):
        self.pool, self.validate_crcs = pool, validate_crcs
        self.batch: list[tuple[int, bytes]] = []
        self.size = 0  # decompressed bytes of the batch
        self.ahead: deque[Future[m.Decompressed]] = deque()

    def add(self, offset: int, body: bytes) -> m.Decompressed:
        """Queue the chunk at ``offset``; returns the oldest batch if too many are ahead."""
        self.batch.append((offset, body))
        self.size += m.uncompressed_size(body)
        if self.size >= _BATCH:
            self._submit()
        return self.ahead.popleft().result() if len(self.ahead) > _AHEAD else []

    def drain(self) -> m.Decompressed:
        """Every queued chunk."""
        self._submit()
        out: m.Decompressed = []
        while self.ahead:
            out += self.ahead.popleft().result()
        return out

    def _submit(self) -> None:
        if self.batch:
            self.ahead.append(self.pool.submit(m.decompress_all, self.batch,
                                               self.validate_crcs))
            self.batch, self.size = [], 0


class _Reader:
    def __init__(self, path: str, channels: tuple[str, ...], fields: dict,
                 validate_crcs: bool, window_rows: int | None = None):
        self.path, self.wanted, self.fields = path, channels, fields
        self.validate_crcs, self.window_rows = validate_crcs, window_rows
        self.schemas: dict[int, tuple[str, str, bytes]] = {}
        self.channels: dict[int, _Channel | None] = {}
        self.slots = m.Slots(len(_FIXED))
        self.slot_of = np.full(1 << 16, m.SKIP, np.int64)
        self.counts: dict[int, int] = {}  # messages per channel id, from the summary
        self.descriptor: dict[str, Any] = {}
        self.run_json: dict[str, Any] | None = None
        self.recorder: dict[str, Any] = {}
        self.bench_id: str | None = None
        self.warnings: list[str] = []
        self.damage: list[Gap] = []
        self.unknown: Counter[int] = Counter()  # opcode -> records skipped
        self.summary = m.Summary()
        self.chunk_times: dict[int, tuple[int, int] | None] = {}  # chunk offset -> log times
        self.loose = bytearray()  # un-chunked message records, walked like a chunk

    def read(self) -> RunArchive:
        parts = list(self.windows())
        if len(parts) == 1:
            return self.archive(parts[0])
        return self.archive({n: pd.concat([p[n] for p in parts], ignore_index=True)
                             for n in self.wanted})

    def windows(self) -> Iterator[dict[str, pd.DataFrame]]:
        """The tables, about :attr:`window_rows` messages of a channel at a time (all at
        once without it); the tables of the channels decoded in Python (events) come whole
        with the last window, and so do the warnings about skipped messages."""
        with open_archive(self.path) as f, ThreadPoolExecutor(_THREADS) as pool:
            yield from self._read(f, _Chunks(pool, self.validate_crcs))
        if self.run_json:
            self.descriptor = {**self.run_json, **self.descriptor}
        yield {name: self._table(name, final=True) for name in self.wanted}

    def archive(self, tables: dict[str, pd.DataFrame]) -> RunArchive:
        """The archive read, with ``tables`` (the windows' or none)."""
        return RunArchive(self.path, tables, self.descriptor, self.warnings, self.recorder,
                          self.bench_id, self.damage, dict(self.unknown))

    # -- the file -------------------------------------------------------------------------
    def _read(self, f, chunks: _Chunks) -> Iterator[dict[str, pd.DataFrame]]:
        size = os.fstat(f.fileno()).st_size
        self.summary = m.read_summary(f, size)
        self.counts = self.summary.counts
        for op, body in self.summary.definitions:
            self._record(op, body)
        keep = (m.OP_SCHEMA, m.OP_CHANNEL, m.OP_MESSAGE, m.OP_CHUNK, m.OP_METADATA)
        for item in m.data_section(f, size, self.summary, keep):
            if self.window_rows and int(self.slots.rows.max()) >= self.window_rows:
                yield {name: self._table(name, final=False) for name in self.wanted}
                self.slots.rows[:] = 0
            if isinstance(item, m.Damage):
                self._chunks(chunks.drain())  # the chunks read before it are whole
                self._flush_loose(item.offset)
                self._gap(Gap.of(item))
                continue
            op, offset, body = item
            if op != m.OP_MESSAGE:
                self._flush_loose(offset)
            if op == m.OP_CHUNK:
                self.chunk_times[offset] = m.chunk_times(body)
                self._chunks(chunks.add(offset, body))
                continue
            if op in keep or op == m.OP_DATA_END:  # in file order with the chunks
                self._chunks(chunks.drain())  # (schemas, channels before their messages)
            if op == m.OP_MESSAGE:
                self.loose += bytes([op]) + len(body).to_bytes(8, "little") + body
            elif op in (m.OP_SCHEMA, m.OP_CHANNEL, m.OP_METADATA):
                self._record(op, body)
            elif op not in m.KNOWN:
                self.unknown[op] += 1
        self._chunks(chunks.drain())
        self._flush_loose(f.tell())

    def _gap(self, gap: Gap) -> None:
        self.damage.append(gap)
        self.warnings.append(f"{self.path}: {gap.describe()}")

    def _flush_loose(self, offset: int) -> None:
        if self.loose:
            buf, self.loose = np.frombuffer(bytes(self.loose), np.uint8), bytearray()
            try:
                self._walk(buf, offset)
            except m.Damage as damage:  # un-chunked messages: the rest of this run is lost
                self._gap(Gap(damage.offset, damage.reason, "record"))

    def _chunks(self, decompressed: m.Decompressed) -> None:
        """Walk each decompressed chunk; a damaged one is skipped (what of it was walked
        before a malformed record stays)."""
        for offset, buf in decompressed:
            times = self.chunk_times.pop(offset, None) or (None, None)
            try:
                if isinstance(buf, ValueError):
                    raise m.Damage(offset, str(buf))
                self._walk(buf, offset)
            except m.Damage as damage:
                self._gap(Gap(offset, damage.reason, "chunk", *times))

    def _walk(self, buf: np.ndarray, offset: int) -> None:
        """All records of a chunk: the kernel copies fixed-size messages, stopping for what
        Python handles (schemas, channels, string payloads) and for blocks to grow."""
        pos, args = 0, self.slots.args()
        while True:
            stop, pos, slot = m.walk(buf, pos, _HEADER, self.slot_of, *args)
            if stop == m.STOP_END:
                if pos < buf.size:
                    raise m.Damage(offset, f"malformed record at byte {pos} of the chunk")
                return
            if stop == m.STOP_FULL:
                self.slots.grow()
            else:
                length = int(m.le(buf, pos + 1, 8))
                body = buf[pos + 9:pos + 9 + length].tobytes()
                if buf[pos] == m.OP_MESSAGE:
                    if length < m.MESSAGE_HEAD:
                        raise m.Damage(offset, "message record shorter than its header")
                    self._message(int.from_bytes(body[:2], "little"), body[m.MESSAGE_HEAD:])
                else:
                    self._record(int(buf[pos]), body)
                pos += 9 + length
            args = self.slots.args()

    # -- records --------------------------------------------------------------------------
    def _record(self, op: int, body: bytes) -> None:
        if op == m.OP_SCHEMA:
            sid, name, encoding, data = m.schema(body)
            self.schemas[sid] = (name, encoding, data)
        elif op == m.OP_CHANNEL:
            cid, sid, topic, encoding = m.channel(body)
            if cid not in self.channels:
                self.channels[cid] = self._plan(cid, topic, encoding, self.schemas.get(sid))
        elif op == m.OP_METADATA:
            name, meta = m.metadata(body)
            if name == RUN_METADATA:
                self.descriptor = m.descriptor(meta)
            elif name == RECORDER_METADATA:
                self.recorder = m.descriptor(meta)
        elif op not in m.KNOWN:
            self.unknown[op] += 1

    def _message(self, cid: int, payload: bytes) -> None:
        ch = self.channels.get(cid)
        if ch is None:
            return
        if ch.codec is None:  # the JSON run descriptor: the first one counts
            if self.run_json is None:
                try:
                    self.run_json = json.loads(payload)
                except ValueError:
                    _drop(ch, "not JSON", 1)
            return
        try:
            ch.rows.append(ch.codec.decode(payload))
        except ValueError as err:
            _drop(ch, str(err), 1)

    def _plan(self, cid: int, topic: str, encoding: str,
              schema: tuple[str, str, bytes] | None) -> _Channel | None:
        """What to do with the messages of a new channel: a slot of the kernel, Python, or
        nothing (topics of no interest)."""
        keys = _keys_of(topic)
        if keys is None:
            return None
        if topic == keys.run:
            self.slot_of[cid] = m.IN_PYTHON
            return _Channel("run", topic, None, [])
        name = next((n for n in self.wanted if getattr(keys, n) == topic), None)
        if name is None:
            return None
        if self.bench_id not in (None, keys.bench_id):
            self.warnings.append(f"{self.path}: {topic} ignored: the file is of bench "
                                 f"{self.bench_id}")
            return None
        codec = CODECS[name]
        if encoding != MESSAGE_ENCODING or schema is None or schema[0] != codec.schema_name:
            self.warnings.append(f"{self.path}: {topic} ignored: encoding {encoding!r}, "
                                 f"schema {schema and schema[0]!r}; expected "
                                 f"{MESSAGE_ENCODING} {codec.schema_name}")
            return None
        self.bench_id = keys.bench_id
        codec = recorded_codec(codec, schema[2])
        fields = [f for f in self._fields_of(name) if f in codec.cls._fields]
        if codec.has_string:
            self.slot_of[cid] = m.IN_PYTHON
        else:
            slot = _FIXED.index(name)
            capacity = self.counts.get(cid, 1 << 16)
            self.slots.setup(slot, record_dtype(codec), fields, codec.version,
                             min(capacity, 2 * self.window_rows) if self.window_rows
                             else capacity)
            self.slot_of[cid] = slot
        return _Channel(name, topic, codec, fields)

    def _fields_of(self, name: str) -> list[str]:
        every = list(CODECS[name].cls._fields)
        wanted = self.fields.get(name)
        if wanted is None:
            return every
        unknown = [f for f in wanted if f not in every]
        if unknown:
            raise ValueError(f"{name}: unknown field(s) {unknown}; the fields are {every}")
        return [f for f in every if f in wanted]

    # -- tables ---------------------------------------------------------------------------
    def _table(self, name: str, final: bool) -> pd.DataFrame:
        """The table ``name`` of the rows read since the last window; with ``final``, the
        warnings about its skipped messages too."""
        codec, fields = CODECS[name], self._fields_of(name)
        mine = [ch for ch in self.channels.values() if ch is not None and ch.name == name]
        for ch in mine if final else ():
            for reason, n in ch.bad.items():
                self.warnings.append(f"{self.path}: {ch.topic}: {n} message(s) skipped "
                                     f"({reason})")
        if codec.has_string:
            rows = [r for ch in mine for r in ch.rows] if final else []
            return pd.DataFrame.from_records(rows, columns=list(codec.cls._fields))[fields]
        slot = _FIXED.index(name)
        dtype = record_dtype(codec)
        if self.slots.dtypes[slot] is None:
            return pd.DataFrame({f: np.empty(0, dtype[f]) for f in fields})
        columns = self.slots.arrays(slot, copy=self.window_rows is not None)
        n = len(next(iter(columns.values()))) if columns else 0
        table = pd.DataFrame({f: columns[f] if f in columns else np.full(n, np.nan, dtype[f])
                              for f in fields}, copy=False)
        if final:
            self._bad_warnings(name, slot, mine)
        return table

    def _bad_warnings(self, name: str, slot: int, mine: list[_Channel]) -> None:
        topic = mine[0].topic if mine else name
        version = int(self.slots.versions[slot])
        for reason, n in zip(("payload size differs from the codec's",
                              f"not CDR wire version {version}, the version of this channel's "
                              "schema: recorded by another valvebench version?"),
                             self.slots.bad[slot]):
            if n:
                self.warnings.append(f"{self.path}: {topic}: {n} message(s) skipped "
                                     f"({reason})")


def schema_fields(data: bytes) -> tuple[str, ...]:
    """The field names of a ros2msg schema text (``type name  # comment`` lines)."""
    names = []
    for line in data.decode(errors="replace").splitlines():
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


def _drop(ch: _Channel, reason: str, n: int) -> None:
    ch.bad[reason] = ch.bad.get(reason, 0) + n
