"""The recorder service: everything under ``valvebench/<bench-id>/**`` → :class:`ArchiveWriter`.

Threads: zenoh's callback threads only stamp the receive time and queue (key, bytes); one
writer thread (``recorder-writer``) decodes the bench time stamps, writes and flushes. Log
times follow the run's clock (:mod:`valvebench.daq.recorder.clock`): the ``stamp`` of the
first stamped message (the daq's wall-clock time of its bench time) anchors bench time to the
wall clock; for an older wire version without one, its receive time (``time.time_ns()``).

Memory is bounded (:class:`RecorderLimits`): a payload larger than its key's limit is dropped
before it is copied out of zenoh, the queue to the writer holds at most so many messages and
payload bytes, and at most ``max_keys`` keys besides the bench's own are recorded; what does
not fit is dropped,
counted per key (``status()["dropped"]``) and logged once per key.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

from ..wire import BenchKeys, Codec, CodecError, codec_for_key, decode_known
from .clock import bench_times
from .writer import ArchiveWriter, WriterOptions

log = logging.getLogger(__name__)

_STOP = object()
_RUN_REPLY = "run-reply"  # queue tag: a descriptor from the query, stored as metadata only
_LOG_EVERY_S = 10.0  # at most one warning per key in this time


#: payload limit of keys without a codec (run descriptor, metrics: a few KiB of JSON)
JSON_MAX_PAYLOAD = 256 * 1024
#: room for the text of a message whose last field is a string (events)
TEXT_MAX = 4096
#: the kinds of drop counted in ``status()["dropped"]``
DROPS = ("oversize", "queue_full", "too_many_keys")
#: the key under which messages of keys beyond ``max_keys`` are counted
OTHER_KEYS = "(keys beyond max_keys)"


def _fixed_size(codec: Codec) -> int:
    """Bytes of ``codec``'s payload with an empty string (if it has one)."""
    n = len(codec.columns)
    return len(codec.encode(codec.from_flat([0] * (n - codec.has_string)
                                            + [""] * codec.has_string)))


def default_max_payload(codec: Codec | None) -> int:
    """The payload limit of a key with ``codec``: 4× its fixed size (room for a later wire
    version; at least 1 KiB) plus :data:`TEXT_MAX` for a string, else :data:`JSON_MAX_PAYLOAD`."""
    if codec is None:
        return JSON_MAX_PAYLOAD
    return max(1024, 4 * _fixed_size(codec)) + (TEXT_MAX if codec.has_string else 0)


@dataclass(frozen=True)
class RecorderLimits:
    """Memory bounds of the recorder (docs/recorder.md, memory bounds)."""

    max_payload: int | None = None  # bytes per message on every key; None: per key type
    max_keys: int = 256  # keys recorded besides the bench's own (codec keys, run, metrics)
    queue_messages: int = 100_000  # messages waiting for the writer (~25 s at the bench rate)
    queue_bytes: int = 64 << 20  # payload bytes waiting for the writer

    def __post_init__(self) -> None:
        for name in ("max_payload", "max_keys", "queue_messages", "queue_bytes"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, int) or value <= 0):
                raise ValueError(f"recorder limit {name} must be a positive integer, "
                                 f"not {value!r}")

    def payload_limit(self, codec: Codec | None) -> int:
        return self.max_payload or default_max_payload(codec)


class RecorderService:
    """Records bench ``bench_id`` from ``session`` into ``out`` (context manager)."""

    def __init__(self, session: zenoh.Session, bench_id: str, out: str | Path,
                 options: WriterOptions = WriterOptions(),
                 attachments: dict[str, bytes] | None = None,
                 limits: RecorderLimits = RecorderLimits()):
        self.session, self.keys = session, BenchKeys(bench_id)
        self.out, self.options, self.limits = Path(out), options, limits
        self._attach_first = dict(attachments or {})
        self.messages: Counter[str] = Counter()
        self.bad: Counter[str] = Counter()
        self.bytes = 0
        self.writer: ArchiveWriter | None = None
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._queued = self._queued_bytes = 0  # in the queue, under _qlock
        self.max_backlog = self.max_backlog_bytes = 0
        self.dropped: dict[str, Counter[str]] = {kind: Counter() for kind in DROPS}
        self._limit: dict[str, int] = {}  # key -> payload limit
        self._other_keys = 0  # keys in _limit that carry no bench message
        self._qlock = threading.Lock()  # the queue's accounting (zenoh's threads + writer)
        self._warned_drop: set[tuple[str, str]] = set()
        self._warned: dict[str, float] = {}
        self._codecs: dict[str, Codec | None] = {}
        self._lock = threading.Lock()  # the counters (written by the writer thread)
        self._declared: list = []
        self._thread = threading.Thread(target=self._run, name="recorder-writer", daemon=True)
        self._run_known = False  # a run descriptor has been recorded
        self._asked_again = False

    # -- lifecycle ----------------------------------------------------------------------------
    def start(self) -> "RecorderService":
        """Open the first file (:class:`ArchiveError` if ``out`` is unwritable), subscribe,
        ask for the run descriptor."""
        self.writer = ArchiveWriter(self.out, self.keys.bench_id, self.options)
        try:
            self._start()
        except BaseException:
            self.close()
            raise
        return self

    @property
    def attachments(self) -> dict[str, bytes]:
        """The files attached to the archive (name -> bytes)."""
        return self.writer.attachments if self.writer is not None else dict(self._attach_first)

    @property
    def _writer(self) -> ArchiveWriter:
        """The archive being written (after :meth:`start`)."""
        if self.writer is None:
            raise RuntimeError("the recorder is not started")
        return self.writer

    def _start(self) -> None:
        for name, data in self._attach_first.items():
            self._writer.attach(name, data)
        self._thread.start()
        s, k = self.session, self.keys
        self._declared += [s.declare_subscriber(k.all, self._on_sample),
                           s.liveliness().declare_token(k.alive("recorder"))]
        s.get(k.run, self._on_run_reply, timeout=2.0)
        log.info("recording", extra={"key": k.all, "file": str(self._writer.path)})

    def close(self) -> None:
        """Stop receiving, write what is queued, finish the indexed file; idempotent."""
        for entity in reversed(self._declared):
            entity.undeclare()
        self._declared = []
        if self._thread.is_alive():
            self._queue.put(_STOP)
            self._thread.join()
        if self.writer is not None:
            self.writer.close()

    def __enter__(self) -> "RecorderService":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def status(self) -> dict[str, Any]:
        """Counters, JSON-friendly."""
        w = self.writer
        with self._lock:
            messages, bad = dict(self.messages), dict(self.bad)
            files = [str(p) for p in w.files] if w else []
        with self._qlock:
            dropped = {kind: dict(c) for kind, c in self.dropped.items()}
            backlog = {"backlog": self._queued, "backlog_bytes": self._queued_bytes,
                       "max_backlog": self.max_backlog,
                       "max_backlog_bytes": self.max_backlog_bytes}
        return {"messages": messages, "total": sum(messages.values()), "bytes": self.bytes,
                "undecodable": bad, "files": files, "dropped": dropped, **backlog}

    # -- zenoh's threads ----------------------------------------------------------------------
    def _on_sample(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            key = str(sample.key_expr)
            self._offer(key, key, sample.payload)

    def _on_run_reply(self, reply: zenoh.Reply) -> None:
        if reply.ok is not None:
            self._offer(self.keys.run, _RUN_REPLY, reply.ok.payload)

    def _offer(self, key: str, tag: str, payload: zenoh.ZBytes) -> None:
        """Queue (``tag``, payload bytes, receive time) if the limits let ``key``'s message
        in, else drop and count it; the payload is copied out of zenoh only if queued."""
        size, limit = len(payload), self._payload_limit(key)
        if limit is None:
            self._drop("too_many_keys", OTHER_KEYS, size)
        elif size > limit:
            self._drop("oversize", key, size)
        elif self._reserve(size):
            self._queue.put((tag, payload.to_bytes(), time.time_ns()))
        else:
            self._drop("queue_full", key, size)

    def _payload_limit(self, key: str) -> int | None:
        """``key``'s payload limit; None for a new key of no bench message beyond
        ``limits.max_keys`` such keys (the bench's own keys are always recorded)."""
        limit = self._limit.get(key)
        if limit is None:
            codec = codec_for_key(self.keys, key)
            with self._qlock:
                if codec is None and key not in (self.keys.run, self.keys.metrics):
                    if self._other_keys >= self.limits.max_keys:
                        return None
                    self._other_keys += 1
                limit = self._limit[key] = self.limits.payload_limit(codec)
        return limit

    def _reserve(self, size: int) -> bool:
        """Count a message of ``size`` bytes into the queue, if it fits."""
        with self._qlock:
            if (self._queued >= self.limits.queue_messages
                    or self._queued_bytes + size > self.limits.queue_bytes):
                return False
            self._queued += 1
            self._queued_bytes += size
            self.max_backlog = max(self.max_backlog, self._queued)
            self.max_backlog_bytes = max(self.max_backlog_bytes, self._queued_bytes)
            return True

    def _release(self, size: int) -> None:
        with self._qlock:
            self._queued -= 1
            self._queued_bytes -= size

    def _drop(self, kind: str, key: str, size: int) -> None:
        with self._qlock:
            self.dropped[kind][key] += 1
            first = (kind, key) not in self._warned_drop
            self._warned_drop.add((kind, key))
        if first:
            reason = {"oversize": f"larger than the key's limit of {self._limit.get(key)} bytes",
                      "queue_full": f"the writer's queue is full ({self.limits.queue_messages} "
                                    f"messages, {self.limits.queue_bytes} bytes)",
                      "too_many_keys": f"{self.limits.max_keys} keys are being recorded "
                                       f"already"}[kind]
            log.warning("message dropped: %s (logged once per key; status() counts them)",
                        reason, extra={"key": key, "bytes": size, "drop": kind})

    # -- the writer thread --------------------------------------------------------------------
    def _run(self) -> None:
        wait = self.options.flush_interval_s / 4
        while True:
            try:
                item = self._queue.get(timeout=wait)
            except queue.Empty:
                self._writer.poll()
                continue
            if item is _STOP:
                return
            self._release(len(item[1]))
            try:
                self._handle(*item)
            except Exception as err:  # a full disk, a bad record: keep going, say so
                self._warn(f"write {item[0]}", "recording failed", repr(err))

    def _handle(self, key: str, payload: bytes, recv_ns: int) -> None:
        if key == _RUN_REPLY:
            self._set_run(payload)
            return
        stamp_ns, wall_ns = self._stamp(key, payload)
        with self._lock:
            self._writer.write(key, payload, recv_ns, stamp_ns, wall_ns)
            self.messages[key] += 1
            self.bytes += len(payload)
        if key == self.keys.run:
            self._set_run(payload)
        elif key == self.keys.command and not self._run_known and not self._asked_again:
            # the controller came up after our query and its put went by before our
            # subscription reached it: ask once more now that it is answering samples
            self._asked_again = True
            self.session.get(self.keys.run, self._on_run_reply, timeout=2.0)

    def _stamp(self, key: str, payload: bytes) -> tuple[int | None, int | None]:
        """The message's bench time (``stamp_ns``) and its ``stamp`` (ns since the epoch), each
        None where it has none (no codec, no stamp, an older wire version without ``stamp``,
        undecodable)."""
        if key not in self._codecs:
            self._codecs[key] = codec_for_key(self.keys, key)
        codec = self._codecs[key]
        if codec is None:
            return None, None
        try:
            return bench_times(decode_known(codec, payload))
        except CodecError as err:
            with self._lock:
                self.bad[key] += 1
            self._warn(key, "undecodable payload stored as it arrived", str(err))
            return None, None

    def _set_run(self, payload: bytes) -> None:
        try:
            descriptor = json.loads(payload)
            if not isinstance(descriptor, dict):
                raise ValueError("not a JSON object")
        except ValueError as err:
            self._warn(self.keys.run, "run descriptor is not a JSON object", str(err))
            return
        self._writer.set_run(descriptor)
        self._run_known = True
        attached = self._writer.attach_files(descriptor)
        log.info("run descriptor recorded", extra={"fields": len(descriptor),
                                                    "attached": attached})

    def _warn(self, key: str, message: str, error: str) -> None:
        now = time.monotonic()
        if now - self._warned.get(key, -_LOG_EVERY_S) >= _LOG_EVERY_S:
            self._warned[key] = now
            log.warning(message, extra={"key": key, "error": error,
                                        "count": self.bad.get(key, 0)})
