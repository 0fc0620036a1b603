"""How :mod:`valvebench.analysis.archive` reads a file (:class:`Reader`).

A 1-hour 1 kHz run is ~11 M messages; decoding them one by one in Python would take longer
than analysing them. So the file is read one top-level record at a time (:mod:`._mcap`):

* the Chunks are decompressed (zstd, lz4 or none) on a two-thread pool, in batches of
  ~1 MiB (a task per chunk cost more in thread hand-offs than it gained) up to 16 batches
  ahead of the reader: enough to go on decompressing while the calling thread computes a
  window's metrics (4 ahead made a 1-hour run 15–20 % slower), and only ~16 MiB held.
  Their CRCs are checked unless the caller opts out for compressed ones
  (:func:`._mcap.decompress`);
* the requested fields of every fixed-size payload are copied straight into one column
  block per channel and field width (:mod:`._slots`), at the offsets of
  :func:`record_dtype` (the CDR layout of :mod:`valvebench.daq.wire.cdr`), checking each
  payload's size, CDR header and version byte as the codecs' ``decode`` does. Two ways do
  it: in files of up to :data:`KERNEL_ABOVE_MESSAGES`, numpy gathers the messages a
  batch of chunks' Message Indexes point at (:mod:`._gather`); a numba kernel
  (:mod:`._kernel`) walks the records of larger files, of chunks without indexes or that
  they do not describe (zero-padded payloads, damage), and of un-chunked messages. Blocks
  are sized from the summary's message counts when there is a summary, else grown by
  doubling;
* everything else (schemas, channels, metadata, the JSON run descriptor, events, which
  carry a string) goes through Python and the codecs' own ``decode``: those are few.

With a window size, the column blocks are copied out and refilled every ~``window_rows``
messages of a channel (:meth:`Reader.windows`); without one they are the tables.
"""

from __future__ import annotations

import json
import os
from collections import Counter, deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Iterator, Sequence

import numpy as np
import pandas as pd

from valvebench.daq.wire import Codec
from valvebench.daq.wire.archive import RECORDER_METADATA, RUN_METADATA
from valvebench.daq.wire.cdr import CDR_LE, MESSAGE_ENCODING

from . import _gather as g
from . import _mcap as m
from ._slots import IN_PYTHON, SKIP, Slots
from .archive import (CODECS, Gap, RunArchive, keys_of, open_archive, record_dtype,
                      recorded_codec, summary_of)

_FIXED = tuple(n for n, c in CODECS.items() if not c.has_string)  # kernel slots, in order
_HEADER = int.from_bytes(CDR_LE, "little")  # the representation identifier
_BATCH = 1 << 20  # bytes of decompressed records per pool task
_AHEAD = 16  # batches being decompressed ahead of the reader
_THREADS = 2  # decompressing; the calling thread walks the chunks meanwhile
#: files of more messages (the summary's count) are walked by the numba kernel, which copies
#: a message in about a third of the time of the index-driven copy but takes ~0.8 s to load
#: (its import and cached code): the break-even measured by ``bench/archive_read.py --paths``
KERNEL_ABOVE_MESSAGES = 3_000_000
_INDEXES = (m.OP_MESSAGE_INDEX, m.MESSAGE_INDEXES)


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
        self.join = True  # the batches' records end to end too (for the copy by index)
        self.batch: list[tuple[int, bytes]] = []
        self.size = 0  # decompressed bytes of the batch
        self.ahead: deque[Future[m.Batch]] = deque()

    def add(self, offset: int, body: bytes) -> list[m.Batch]:
        """Queue the chunk at ``offset``; returns the oldest batch if too many are ahead."""
        self.batch.append((offset, body))
        self.size += m.uncompressed_size(body)
        if self.size >= _BATCH:
            self._submit()
        return [self.ahead.popleft().result()] if len(self.ahead) > _AHEAD else []

    def drain(self) -> list[m.Batch]:
        """Every queued chunk."""
        self._submit()
        out = []
        while self.ahead:
            out.append(self.ahead.popleft().result())
        return out

    def _submit(self) -> None:
        if self.batch:
            self.ahead.append(self.pool.submit(m.decompress_all, self.batch,
                                               self.validate_crcs, self.join))
            self.batch, self.size = [], 0


class Reader:
    def __init__(self, path: str, channels: tuple[str, ...], fields: dict,
                 validate_crcs: bool, window_rows: int | None = None):
        self.path, self.wanted, self.fields = path, channels, fields
        self.validate_crcs, self.window_rows = validate_crcs, window_rows
        self.schemas: dict[int, tuple[str, str, bytes]] = {}
        self.channels: dict[int, _Channel | None] = {}
        self.slots = Slots(len(_FIXED))
        self.slot_of = np.full(1 << 16, SKIP, np.int64)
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
        self.indexes: dict[int, list[tuple[int, np.ndarray]] | None] = {}  # chunk offset ->
        # (channel id, message offsets) of its Message Indexes; None: one did not parse
        self.last_chunk: int | None = None
        self.by_index = True  # copy chunks by their Message Indexes (else the kernel)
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
        self.summary = summary_of(self.path)  # (the batch has read it: cached)
        self.counts = self.summary.counts
        self.by_index = chunks.join = sum(self.counts.values()) <= KERNEL_ABOVE_MESSAGES
        for op, body in self.summary.definitions:
            self._record(op, body)
        keep: tuple[int, ...] = (m.OP_SCHEMA, m.OP_CHANNEL, m.OP_MESSAGE, m.OP_CHUNK,
                                 m.OP_METADATA, *(_INDEXES if self.by_index else ()))
        for item in m.data_section(f, size, self.summary, keep):
            if not isinstance(item, m.Damage) and item[0] in _INDEXES:
                if self.by_index:  # one record, or all of a chunk's as the summary sizes them
                    self._index(m.split_records(item[2]) if item[0] == m.MESSAGE_INDEXES
                                else [(item[0], item[2])])
                continue
            if self.window_rows and int(self.slots.rows.max()) >= self.window_rows:
                yield {name: self._table(name, final=False) for name in self.wanted}
                self.slots.rows[:] = 0
            if isinstance(item, m.Damage):
                self.last_chunk = None
                self._chunks(chunks.drain())  # the chunks read before it are whole
                self._flush_loose(item.offset)
                self._gap(Gap.of(item))
                continue
            op, offset, body = item
            self.last_chunk = None
            if op != m.OP_MESSAGE:
                self._flush_loose(offset)
            if op == m.OP_CHUNK:
                self.chunk_times[offset] = m.chunk_times(body)
                self.indexes[offset], self.last_chunk = [], offset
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

    def _chunks(self, batches: list[m.Batch]) -> None:
        """Copy the decompressed chunks by their Message Indexes (:mod:`._gather`), and walk
        with the kernel what that leaves; a damaged chunk is skipped (what of it was walked
        before a malformed record stays)."""
        for batch in batches:
            self._batch(batch)

    def _batch(self, batch: m.Batch) -> None:
        indexes = [self.indexes.pop(offset, None) for offset, _ in batch.chunks]
        resume = (0, 0) if batch.records is None or not self.by_index else g.copy_batch(
            batch.records, [buf.size for _, buf in batch.chunks],  # type: ignore[union-attr]
            indexes, _HEADER, self.slot_of, self.slots, self._record, self._message)
        for i, (offset, buf) in enumerate(batch.chunks):
            times = self.chunk_times.pop(offset, None) or (None, None)
            if resume is None or i < resume[0]:
                continue
            try:
                if isinstance(buf, ValueError):
                    raise m.Damage(offset, str(buf))
                self._walk(buf, offset, resume[1] if i == resume[0] else 0)
            except m.Damage as damage:
                self._gap(Gap(offset, damage.reason, "chunk", *times))

    def _index(self, records: Sequence[tuple[int, bytes | memoryview]] | None) -> None:
        """Message Index records (opcode, body): of the chunk just read, if any. One that
        does not parse leaves its chunk to the kernel."""
        if self.last_chunk is None:
            return
        ix = self.indexes.get(self.last_chunk)
        for op, body in records or [(0, b"")]:
            parsed = g.index_offsets(body) if op == m.OP_MESSAGE_INDEX else None
            if parsed is None or ix is None:
                self.indexes[self.last_chunk] = None
                return
            ix.append(parsed)

    def _walk(self, buf: np.ndarray, offset: int, pos: int = 0) -> None:
        """The records of a chunk from byte ``pos``: the kernel copies fixed-size messages,
        stopping for what Python handles (schemas, channels, string payloads) and for blocks
        to grow."""
        from . import _kernel as k  # numba: loaded only for what needs it

        args = self.slots.args()
        while True:
            stop, pos, slot = k.walk(buf, pos, _HEADER, self.slot_of, *args)
            if stop == k.STOP_END:
                if pos < buf.size:
                    raise m.Damage(offset, f"malformed record at byte {pos} of the chunk")
                return
            if stop == k.STOP_FULL:
                self.slots.grow()
            else:
                length = int.from_bytes(buf[pos + 1:pos + 9].tobytes(), "little")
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
        keys = keys_of(topic)
        if keys is None:
            return None
        if topic == keys.run:
            self.slot_of[cid] = IN_PYTHON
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
        fields = [f for f in self._fields_of(name) if f in codec.columns]
        if codec.has_string:
            self.slot_of[cid] = IN_PYTHON
        else:
            slot = _FIXED.index(name)
            capacity = self.counts.get(cid, 1 << 16)
            self.slots.setup(slot, record_dtype(codec), fields, codec.version,
                             min(capacity, 2 * self.window_rows) if self.window_rows
                             else capacity)
            self.slot_of[cid] = slot
        return _Channel(name, topic, codec, fields)

    def _fields_of(self, name: str) -> list[str]:
        """The columns of table ``name`` asked for: all, or those of ``fields[name]`` (a
        nested field's name, ``stamp``, stands for its members' columns)."""
        every = list(CODECS[name].columns)
        wanted = self.fields.get(name)
        if wanted is None:
            return every
        members = {c: c.split(".", 1)[0] for c in every}
        unknown = [f for f in wanted if f not in every and f not in members.values()]
        if unknown:
            raise ValueError(f"{name}: unknown field(s) {unknown}; the fields are {every}")
        return [c for c in every if c in wanted or members[c] in wanted]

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
            return pd.DataFrame.from_records([codec.flat(r) for r in rows],
                                             columns=list(codec.columns))[fields]
        slot = _FIXED.index(name)
        dtype = record_dtype(codec)
        if self.slots.dtypes[slot] is None:
            return pd.DataFrame({f: np.empty(0, dtype[f]) for f in fields})
        columns = self.slots.arrays(slot, copy=self.window_rows is not None)
        n = len(next(iter(columns.values()))) if columns else 0
        table = pd.DataFrame({f: columns[f] if f in columns else _missing(n, dtype[f])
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


def _missing(n: int, dtype: np.dtype) -> np.ndarray:
    """The column of a field the recorded wire version lacks: NaN, of ``dtype`` if it is a
    float, else float64 (an integer has no NaN)."""
    return np.full(n, np.nan, dtype if dtype.kind == "f" else np.float64)


def _drop(ch: _Channel, reason: str, n: int) -> None:
    ch.bad[reason] = ch.bad.get(reason, 0) + n
