"""ArchiveWriter: (zenoh key, payload bytes) → MCAP files laid out as
:mod:`valvebench.daq.wire.archive`.

Time: one clock per run (:class:`~valvebench.daq.recorder.clock.RunClock`): ``log_time`` is the
run's wall-clock origin plus the message's bench time, ``publish_time`` equals it, and the origin
is stored as metadata :data:`~valvebench.daq.wire.archive.CLOCK_METADATA` in every file.

Crash safety: chunks are small and the open chunk is completed and handed to the OS at least
every ``flush_interval_s`` of wall time (on a write, or on :meth:`ArchiveWriter.poll` when the
stream is idle), so a SIGKILL loses at most that much data; :meth:`ArchiveWriter.close` writes
the indexed summary (:func:`.summary.finish`: without the empty groups mcap's writer indexes).
Files split by duration (log time) and size; each file gets the recorder metadata, the run
metadata and the attachments again.

Not thread-safe: one thread writes (the recorder's writer thread, or an offline run).
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Callable

from mcap.writer import CompressionType, Writer

from .. import __version__
from . import summary
from .clock import RunClock, bench_times
from ..events import event_level, event_text
from ..wire import (DEFAULT_BENCH_ID, EVENT, MESSAGE_ENCODING, SCHEMA_ENCODING, BenchKeys,
                    Codec, CodecError, codec_for_key)
from ..wire import archive, ros_log
from .errors import ArchiveError

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}
_MEDIA_TYPES = {".toml": "application/toml", ".json": "application/json",
                ".txt": "text/plain"}


@dataclass(frozen=True)
class WriterOptions:
    """Chunking, flushing and splitting of the archive (see docs/recorder.md for the choice)."""

    chunk_size: int = 128 * 1024  # bytes of uncompressed chunk data before a chunk completes
    flush_interval_s: float = 0.25  # wall time between forced chunk completions + flushes
    compression: str = "zstd"  # "zstd", "lz4" or "none"
    split_duration_s: float = 600.0  # log time per file
    split_size: int = 1 << 30  # bytes per file
    fsync: bool = False  # also os.fsync on every flush (survives a power cut, costs I/O)

    def __post_init__(self) -> None:
        if self.compression not in _COMPRESSION:
            raise ValueError(f"compression {self.compression!r}: one of {sorted(_COMPRESSION)}")
        if self.chunk_size <= 0 or self.flush_interval_s <= 0:
            raise ValueError("chunk_size and flush_interval_s must be positive")
        if self.split_duration_s <= 0 or self.split_size <= 0:
            raise ValueError("split_duration_s and split_size must be positive")


def string_map(record: dict[str, Any]) -> dict[str, str]:
    """An MCAP metadata map: strings as they are, everything else JSON-encoded."""
    return {str(k): v if isinstance(v, str) else json.dumps(v, default=str)
            for k, v in record.items()}


def check_folder(folder: str | os.PathLike) -> Path:
    """Create ``folder`` if needed and prove it writable; :class:`ArchiveError` names it."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError as err:
        raise ArchiveError(f"cannot write archives to {folder}: {err.strerror or err}") from err
    return folder


def clock_record(origin_ns: int) -> dict[str, str]:
    """The metadata of the run's clock: log_time = origin_ns + a message's bench time."""
    origin = datetime.datetime.fromtimestamp(origin_ns / 1e9, datetime.timezone.utc)
    return {"origin_ns": str(origin_ns), "origin": origin.isoformat(timespec="microseconds"),
            "log_time": "origin_ns + bench stamp_ns; messages without a stamp: the latest one"}


def utc_stamp(ns: int) -> str:
    """``20261213T014500Z`` for ``ns`` since the epoch."""
    t = datetime.datetime.fromtimestamp(ns / 1e9, datetime.timezone.utc)
    return t.strftime("%Y%m%dT%H%M%SZ")


class ArchiveWriter:
    """Writes one run as one or more MCAP files (context manager).

    ``target`` is a folder (files ``<folder>/<bench-id>_<UTC start>_<index>.mcap``) or a path
    ending in ``.mcap`` (that file, then ``<stem>_<index>.mcap`` for the splits).
    """

    def __init__(self, target: str | os.PathLike, bench_id: str = DEFAULT_BENCH_ID,
                 options: WriterOptions = WriterOptions(),
                 clock: Callable[[], float] = time.monotonic, origin_ns: int | None = None):
        """``origin_ns``: the wall-clock time of bench time 0 when it is known (an offline run);
        else the first stamped message sets it (:class:`RunClock`)."""
        self.keys, self.options, self._clock = BenchKeys(bench_id), options, clock
        self.started_ns = time.time_ns()
        self.run_clock = RunClock(origin_ns)
        self._origins: list[int] = []
        target = Path(target)
        single = target.suffix == ".mcap"
        self.folder = target.parent if single else target
        self._base = target.stem if single else f"{bench_id}_{utc_stamp(self.started_ns)}"
        self._single = single
        self.files: list[Path] = []
        self.messages = 0
        self.payload_bytes = 0
        self._run: list[dict[str, str]] = []
        self._attachments: dict[str, bytes] = {}
        self._file: IO[bytes] | None = None
        self._writer: Writer | None = None
        self._first_log_ns: int | None = None
        self._open()

    # -- the public API -----------------------------------------------------------------------
    def write(self, key: str, payload: bytes, received_ns: int | None = None,
              stamp_ns: int | None = None, wall_ns: int | None = None) -> None:
        """Store ``payload`` as it is on the channel of ``key`` (registered on first use),
        logged at bench time ``stamp_ns`` when the message has one (``wall_ns``: its
        ``stamp``, ns since the epoch, if it carries one), else at the bench's now
        (:class:`RunClock`); ``received_ns`` is its arrival (default: now)."""
        received_ns = time.time_ns() if received_ns is None else received_ns
        if stamp_ns is None:
            log_time_ns = self.run_clock.unstamped(received_ns)
        else:
            log_time_ns = self.run_clock.stamped(stamp_ns, received_ns, wall_ns)
            self._note_origin()
        if self._split_due(log_time_ns):
            self._rotate()
        if self._first_log_ns is None:
            self._first_log_ns = log_time_ns
        channel = self._channels.get(key) or self._register(key)
        self._mcap.add_message(channel, log_time_ns, payload, log_time_ns,
                               sequence=self.messages & 0xFFFFFFFF)
        self.messages += 1
        self.payload_bytes += len(payload)
        if key == self.keys.event:
            self._log_event(payload, log_time_ns)
        self.poll()

    def write_message(self, key: str, codec: Codec, msg: Any) -> None:
        """:meth:`write` of ``msg`` in ``codec``'s bytes, at its own bench times, if any."""
        self.write(key, codec.encode(msg), None, *bench_times(msg))

    def _log_event(self, payload: bytes, log_time_ns: int) -> None:
        """The event again as a ROS 2 Log on :attr:`BenchKeys.event_log`, for log viewers."""
        try:
            event = EVENT.decode(payload)
        except CodecError:  # stored as it came; there is no text to show
            return
        message = ros_log.encode(event.host_ns, event_level(event.kind), "daq", event_text(event))
        channel = self._channels.get(self.keys.event_log) or self._register(self.keys.event_log)
        self._mcap.add_message(channel, log_time_ns, message, log_time_ns,
                               sequence=self.messages & 0xFFFFFFFF)
        self.messages += 1

    def set_run(self, descriptor: dict[str, Any]) -> None:
        """Add the run descriptor as metadata :data:`~valvebench.daq.wire.archive.RUN_METADATA` (this file
        and every later split); a descriptor equal to the last one is not repeated."""
        record = string_map(descriptor)
        if self._run and self._run[-1] == record:
            return
        self._run.append(record)
        self._mcap.add_metadata(archive.RUN_METADATA, record)
        self.flush()

    def attach(self, name: str, data: bytes) -> None:
        """Attach a whole file (parameter files: :data:`~valvebench.daq.wire.archive.ATTACHMENTS`)."""
        self._attachments[name] = bytes(data)
        self._add_attachment(name, self._attachments[name])
        self.flush()

    def attach_files(self, descriptor: dict[str, Any]) -> list[str]:
        """Attach the parameter files the run descriptor names
        (:data:`~valvebench.daq.wire.archive.FILE_ATTACHMENTS`) that are not attached yet and that
        this host can read; returns the attachment names added."""
        added = []
        for field, name in archive.FILE_ATTACHMENTS.items():
            path = descriptor.get(field)
            if not isinstance(path, str) or not path or name in self._attachments:
                continue
            try:
                data = Path(path).read_bytes()
            except OSError:  # a file on the controller's host, not this one
                continue
            self.attach(name, data)
            added.append(name)
        return added

    @property
    def attachments(self) -> dict[str, bytes]:
        """The files attached (name -> bytes), in every split."""
        return dict(self._attachments)

    def poll(self) -> None:
        """Complete the open chunk and flush if ``flush_interval_s`` has passed; call this
        when idle too."""
        if self._clock() - self._last_flush >= self.options.flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Complete the open chunk and hand everything written so far to the OS."""
        self._mcap.flush()  # completes the open chunk, then flushes the file
        if self.options.fsync:
            os.fsync(self._out.fileno())
        self._last_flush = self._clock()

    def close(self) -> None:
        """Write the indexed summary and close the file; idempotent."""
        if self._writer is None or self._file is None:
            return
        summary.finish(self._writer, self._file)  # without mcap's empty summary groups
        self._file.close()
        self._writer = self._file = None

    @property
    def _mcap(self) -> Writer:
        """The MCAP writer of the open file."""
        if self._writer is None:
            raise ArchiveError("archive closed")
        return self._writer

    @property
    def _out(self) -> IO[bytes]:
        """The open file."""
        if self._file is None:
            raise ArchiveError("archive closed")
        return self._file

    @property
    def path(self) -> Path:
        """The file being written (the last one after :meth:`close`)."""
        return self.files[-1]

    def __enter__(self) -> "ArchiveWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- files --------------------------------------------------------------------------------
    def _file_path(self, index: int) -> Path:
        if self._single:
            return self.folder / (f"{self._base}.mcap" if index == 0
                                  else f"{self._base}_{index:03d}.mcap")
        return self.folder / f"{self._base}_{index:03d}.mcap"

    def _open(self) -> None:
        path = self._file_path(len(self.files))
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._file = open(path, "x+b")  # read too: summary.finish rewrites the tail
        except OSError as err:
            raise ArchiveError(f"cannot write archive {path}: {err.strerror or err}") from err
        self.files.append(path)
        opts = self.options
        writer = self._writer = Writer(self._file, chunk_size=opts.chunk_size,
                                       compression=_COMPRESSION[opts.compression])
        writer.start(profile=archive.PROFILE, library=f"valvebench {__version__}")
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._first_log_ns = None
        writer.add_metadata(archive.RECORDER_METADATA, self._recorder_metadata())
        for record in self._run:
            writer.add_metadata(archive.RUN_METADATA, record)
        for origin_ns in self._origins:
            writer.add_metadata(archive.CLOCK_METADATA, clock_record(origin_ns))
        for name, data in self._attachments.items():
            self._add_attachment(name, data)
        self.flush()

    def _recorder_metadata(self) -> dict[str, str]:
        return string_map({"software": f"valvebench {__version__}", "host": platform.node(),
                           "bench_id": self.keys.bench_id, "split_index": len(self.files) - 1,
                           "started": utc_stamp(self.started_ns), "file_opened_ns": time.time_ns(),
                           "chunk_size": self.options.chunk_size,
                           "flush_interval_s": self.options.flush_interval_s,
                           "compression": self.options.compression})

    def _note_origin(self) -> None:
        """Store the clock's origin when it is new (the first stamp, a bench restart)."""
        origin_ns = self.run_clock.origin_ns
        if origin_ns is not None and (not self._origins or self._origins[-1] != origin_ns):
            self._origins.append(origin_ns)
            self._mcap.add_metadata(archive.CLOCK_METADATA, clock_record(origin_ns))

    def _split_due(self, log_time_ns: int) -> bool:
        opts = self.options
        if self._first_log_ns is None:
            return False
        return (log_time_ns - self._first_log_ns >= opts.split_duration_s * 1e9
                or self._out.tell() >= opts.split_size)

    def _rotate(self) -> None:
        self.close()
        self._open()

    # -- schemas and channels -----------------------------------------------------------------
    def _register(self, key: str) -> int:
        codec = codec_for_key(self.keys, key)
        if key == self.keys.event_log:
            schema = self._schema(ros_log.SCHEMA_NAME, SCHEMA_ENCODING, ros_log.SCHEMA)
            encoding = MESSAGE_ENCODING
        elif codec is None:
            schema, encoding = 0, archive.JSON_ENCODING  # schemaless: see daq.wire.archive
        else:
            schema = self._schema(codec.schema_name, SCHEMA_ENCODING, codec.schema)
            encoding = MESSAGE_ENCODING
        self._channels[key] = self._mcap.register_channel(key, encoding, schema,
                                                          dict(archive.CHANNEL_METADATA))
        return self._channels[key]

    def _schema(self, name: str, encoding: str, data: bytes) -> int:
        if name not in self._schemas:
            self._schemas[name] = self._mcap.register_schema(name, encoding, data)
        return self._schemas[name]

    def _add_attachment(self, name: str, data: bytes) -> None:
        media = _MEDIA_TYPES.get(Path(name).suffix, "application/octet-stream")
        now = time.time_ns()
        self._mcap.add_attachment(create_time=now, log_time=now, name=name,
                                    media_type=media, data=data)
