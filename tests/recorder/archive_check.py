"""Reading archives in tests with the official mcap packages only (no valvebench code)."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Channel, Message, Metadata
from mcap_ros2.decoder import DecoderFactory


def decoded(path: Path) -> dict[str, list]:
    """topic -> decoded messages, each channel decoded with the schema stored in the file."""
    out: dict[str, list] = defaultdict(list)
    factory = DecoderFactory()
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            if channel.message_encoding == "json":
                out[channel.topic].append(json.loads(message.data))
            else:
                assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
                out[channel.topic].append(factory.decoder_for("cdr", schema)(message.data))
    return out


def values(msg: object, columns) -> list:
    """The fields ``columns`` (``stamp.sec`` for a nested one's member) of a message another
    library decoded, in that order (for a codec's ``from_flat``)."""
    out = []
    for column in columns:
        value = msg
        for name in column.split("."):
            value = getattr(value, name)
        out.append(value)
    return out


def summary_and_metadata(path: Path):
    """(summary or None, {metadata name: [data maps]}, {attachment name: bytes})."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        meta = defaultdict(list)
        for m in reader.iter_metadata():
            meta[m.name].append(dict(m.metadata))
        attachments = {a.name: a.data for a in reader.iter_attachments()}
    return summary, meta, attachments


def salvage(path: Path) -> tuple[dict[str, list[Message]], dict[str, list[dict]], bool]:
    """Stream a possibly truncated file until it ends or breaks: (topic -> messages,
    metadata name -> maps, whether it ended cleanly with a footer)."""
    channels: dict[int, str] = {}
    messages: dict[str, list[Message]] = defaultdict(list)
    meta: dict[str, list[dict]] = defaultdict(list)
    clean = False
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message):
                    messages[channels[record.channel_id]].append(record)
                elif isinstance(record, Metadata):
                    meta[record.name].append(dict(record.metadata))
            clean = True
        except (McapError, EOFError, ValueError, IndexError, struct.error):
            pass  # the truncated end
    return messages, meta, clean


def doctor(path: Path) -> dict:
    """``pymcap-cli doctor`` (an independent MCAP checker) on ``path``: its summary (``errors``,
    ``warnings``, ``messages``, …) plus ``findings``, the error and warning findings."""
    code = "import sys; from pymcap_cli.cli import main; sys.exit(main())"
    out = subprocess.run([sys.executable, "-c", code, "doctor", "--format", "jsonl", str(path)],
                         capture_output=True, text=True, timeout=300)
    lines = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]
    (summary,) = [line for line in lines if line["type"] == "summary"]
    summary["findings"] = [line for line in lines if line["type"] == "finding"
                           and line["severity"] in ("error", "warning")]
    return summary


def stamps(path: Path, topics) -> dict[str, list[tuple[int, int, int]]]:
    """topic -> [(log time, ``stamp_ns``, ``stamp`` in ns since the epoch)] of the messages
    of ``topics``, decoded by mcap-ros2-support with the file's schemas."""
    out: dict[str, list[tuple[int, int, int]]] = defaultdict(list)
    factory = DecoderFactory()
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=list(topics)):
            msg = factory.decoder_for(channel.message_encoding, schema)(message.data)
            wall = msg.stamp.sec * 1_000_000_000 + msg.stamp.nanosec
            out[channel.topic].append((message.log_time, msg.stamp_ns, wall))
    return out


def payloads(path: Path, topic: str) -> list[bytes]:
    """The payloads of ``topic``, in log-time order."""
    with open(path, "rb") as f:
        return [m.data for _, _, m in make_reader(f).iter_messages(topics=[topic])]
