"""The recorder service: everything under ``valvebench/<bench-id>/**`` → :class:`ArchiveWriter`.

Threads: zenoh's callback threads only stamp the receive time and queue (key, bytes); one
writer thread (``recorder-writer``) decodes the time stamps, writes and flushes. ``log_time``
is the receive time (``time.time_ns()``); ``publish_time`` is the message's own ``host_ns``
(samples, commands, events), else the receive time.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import zenoh

from ..wire import BenchKeys, Codec, CodecError, codec_for_key
from .writer import ArchiveWriter, WriterOptions

log = logging.getLogger(__name__)

_STOP = object()
_RUN_REPLY = "run-reply"  # queue tag: a descriptor from the query, stored as metadata only
_LOG_EVERY_S = 10.0  # at most one warning per key in this time
#: run descriptor field naming a parameter file -> attachment name (daq.wire.archive)
_FILE_FIELDS = {"tuning_file": "tuning.toml", "friction_file": "friction.toml",
                "profile_file": "profile.toml", "params_file": "bench_params.toml",
                "bench_config": "bench_config.toml"}


class RecorderService:
    """Records bench ``bench_id`` from ``session`` into ``out`` (context manager)."""

    def __init__(self, session: zenoh.Session, bench_id: str, out: str | Path,
                 options: WriterOptions = WriterOptions(),
                 attachments: dict[str, bytes] | None = None):
        self.session, self.keys = session, BenchKeys(bench_id)
        self.out, self.options = Path(out), options
        self.attachments = dict(attachments or {})
        self.messages: Counter[str] = Counter()
        self.bad: Counter[str] = Counter()
        self.bytes = 0
        self.max_backlog = 0
        self.writer: ArchiveWriter | None = None
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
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

    def _start(self) -> None:
        for name, data in self.attachments.items():
            self.writer.attach(name, data)
        self._thread.start()
        s, k = self.session, self.keys
        self._declared += [s.declare_subscriber(k.all, self._on_sample),
                           s.liveliness().declare_token(k.alive("recorder"))]
        s.get(k.run, self._on_run_reply, timeout=2.0)
        log.info("recording", extra={"key": k.all, "file": str(self.writer.path)})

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
        return {"messages": messages, "total": sum(messages.values()), "bytes": self.bytes,
                "undecodable": bad, "files": files, "backlog": self._queue.qsize(),
                "max_backlog": self.max_backlog}

    # -- zenoh's threads ----------------------------------------------------------------------
    def _on_sample(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._queue.put((str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))

    def _on_run_reply(self, reply: zenoh.Reply) -> None:
        if reply.ok is not None:
            self._queue.put((_RUN_REPLY, reply.ok.payload.to_bytes(), time.time_ns()))

    # -- the writer thread --------------------------------------------------------------------
    def _run(self) -> None:
        wait = self.options.flush_interval_s / 4
        while True:
            try:
                item = self._queue.get(timeout=wait)
            except queue.Empty:
                self.writer.poll()
                continue
            if item is _STOP:
                return
            try:
                self._handle(*item)
            except Exception as err:  # a full disk, a bad record: keep going, say so
                self._warn(f"write {item[0]}", "recording failed", repr(err))

    def _handle(self, key: str, payload: bytes, recv_ns: int) -> None:
        if key == _RUN_REPLY:
            self._set_run(payload)
            return
        publish_ns = self._publish_time(key, payload, recv_ns)
        with self._lock:
            self.writer.write(key, payload, recv_ns, publish_ns)
            self.messages[key] += 1
            self.bytes += len(payload)
        if key == self.keys.run:
            self._set_run(payload)
        elif key == self.keys.command and not self._run_known and not self._asked_again:
            # the controller came up after our query and its put went by before our
            # subscription reached it: ask once more now that it is answering samples
            self._asked_again = True
            self.session.get(self.keys.run, self._on_run_reply, timeout=2.0)
        backlog = self._queue.qsize()
        if backlog > self.max_backlog:
            self.max_backlog = backlog

    def _publish_time(self, key: str, payload: bytes, recv_ns: int) -> int:
        if key not in self._codecs:
            self._codecs[key] = codec_for_key(self.keys, key)
        codec = self._codecs[key]
        if codec is None:
            return recv_ns
        try:
            return getattr(codec.decode(payload), "host_ns", recv_ns) or recv_ns
        except CodecError as err:
            with self._lock:
                self.bad[key] += 1
            self._warn(key, "undecodable payload stored as it arrived", str(err))
            return recv_ns

    def _set_run(self, payload: bytes) -> None:
        try:
            descriptor = json.loads(payload)
            if not isinstance(descriptor, dict):
                raise ValueError("not a JSON object")
        except ValueError as err:
            self._warn(self.keys.run, "run descriptor is not a JSON object", str(err))
            return
        self.writer.set_run(descriptor)
        self._run_known = True
        for field, name in _FILE_FIELDS.items():
            self._attach_file(name, descriptor.get(field))
        log.info("run descriptor recorded", extra={"fields": len(descriptor)})

    def _attach_file(self, name: str, path: Any) -> None:
        """Attach a parameter file the descriptor names, if this host can read it."""
        if not isinstance(path, str) or not path or name in self.attachments:
            return
        try:
            self.attachments[name] = Path(path).read_bytes()
        except OSError as err:
            log.debug("parameter file not attached", extra={"path": path, "error": str(err)})
            return
        self.writer.attach(name, self.attachments[name])

    def _warn(self, key: str, message: str, error: str) -> None:
        now = time.monotonic()
        if now - self._warned.get(key, -_LOG_EVERY_S) >= _LOG_EVERY_S:
            self._warned[key] = now
            log.warning(message, extra={"key": key, "error": error,
                                        "count": self.bad.get(key, 0)})
