"""Benchmark: the recorder's writer (mcap's Python ``Writer`` through ``ArchiveWriter``) beside
foxglove-sdk's ``MCAPWriter`` (Rust), writing the same recorded stream in the same process.

The stream is what the recorder writes for one bench period at 1 kHz: a sample, a command, a
truth and a controller state (CDR payloads made once, outside the timing), each writer with the
recorder's settings: zstd chunks of 128 KiB completed and flushed every 0.25 s of the stream.
Reported per writer: CPU time per message (µs, process CPU over the writes, median of
``--repeat``), the ratio to ``ArchiveWriter``, the file size, and whether rosbags' AnyReader and
``pymcap-cli doctor`` take the file with its JSON run-descriptor channel (the reason the
recorder stays on mcap's writer: foxglove-sdk gives a schemaless JSON channel a ``jsonschema``
schema, which rosbags refuses).

    python bench/archive_writers.py [--seconds 60] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from valvebench.daq.recorder.writer import ArchiveWriter, WriterOptions
from valvebench.daq.wire import (COMMAND, MESSAGE_ENCODING, SAMPLE, SCHEMA_ENCODING, STATE, TRUTH,
                                 AmplifierCommand, BenchKeys, BenchSample, ControllerState,
                                 SimTruth, Time, archive, codec_for_key)

KEYS = BenchKeys()
PERIOD_NS = 1_000_000
ORIGIN_NS = time.time_ns()  # the wall-clock time of the stream's bench time 0


def stream(seconds: float) -> list[tuple[str, bytes, int]]:
    """(key, payload, bench stamp) of ``seconds`` of the recorded 1 kHz stream."""
    out = []
    for i in range(int(seconds * 1000)):
        t = i * PERIOD_NS
        wall = Time.of_ns(ORIGIN_NS + t)
        out += [(KEYS.truth, TRUTH.encode(SimTruth(*[t if f == "stamp_ns" else wall if f == "stamp"
                                                      else 0.001 for f in SimTruth._fields])), t),
                (KEYS.sample, SAMPLE.encode(BenchSample(i, t, wall, t, 1e-3, 1e7, 9e6, 0.01, 1,
                                                        1)), t),
                (KEYS.command, COMMAND.encode(AmplifierCommand(i, i, t, 0.01, True)), t),
                (KEYS.state, STATE.encode(ControllerState(*[
                    wall if f == "stamp" else _state_value(f, i, t)
                    for f in ControllerState._fields])), t)]
    return out


def _state_value(field: str, i: int, t: int) -> object:
    return {"sample_seq": i, "stamp_ns": t}.get(field, 0 if field in ("law",) else 0.5)


def write_archive_writer(path: Path, messages: list[tuple[str, bytes, int]]) -> None:
    options = WriterOptions()
    with ArchiveWriter(path, KEYS.bench_id, options, origin_ns=ORIGIN_NS) as writer:
        writer.write(KEYS.run, json.dumps({"law": "pid"}).encode())
        for key, payload, stamp in messages:
            if key == KEYS.command:
                writer.write(key, payload)
            else:
                writer.write(key, payload, stamp_ns=stamp, wall_ns=ORIGIN_NS + stamp)


def write_foxglove(path: Path, messages: list[tuple[str, bytes, int]]) -> None:
    import foxglove
    from foxglove.mcap import MCAPCompression, MCAPWriteOptions

    context, origin = foxglove.Context(), time.time_ns()
    writer = foxglove.open_mcap(path, context=context, writer_options=MCAPWriteOptions(
        compression=MCAPCompression.Zstd, profile=archive.PROFILE, chunk_size=128 * 1024))
    channels = {}
    for key in {m[0] for m in messages}:
        codec = codec_for_key(KEYS, key)
        assert codec is not None
        channels[key] = foxglove.Channel(key, message_encoding=MESSAGE_ENCODING, schema=foxglove.Schema(
            name=codec.schema_name, encoding=SCHEMA_ENCODING, data=codec.schema),
            metadata=dict(archive.CHANNEL_METADATA), context=context)
    run = foxglove.Channel(KEYS.run, message_encoding=archive.JSON_ENCODING, context=context)
    run.log(json.dumps({"law": "pid"}).encode(), log_time=origin)
    flush_every = 250 * 4  # messages in 0.25 s of the stream: the recorder's flush interval
    for n, (key, payload, stamp) in enumerate(messages):
        channels[key].log(payload, log_time=origin + stamp)
        if n % flush_every == flush_every - 1:
            writer.flush()
    writer.close()


def cpu_us_per_message(write, messages, folder: Path, repeat: int) -> tuple[float, Path]:
    times, path = [], folder / "x.mcap"
    for i in range(repeat):
        path = folder / f"{write.__name__}_{i}.mcap"
        start = time.process_time()
        write(path, messages)
        times.append((time.process_time() - start) / len(messages) * 1e6)
    return statistics.median(times), path


def rosbags_reads(path: Path) -> str:
    from rosbags.highlevel import AnyReader
    try:
        with AnyReader([path]) as reader:
            return f"yes ({sum(1 for _ in reader.messages())} messages)"
    except Exception as err:  # what rosbags says is the figure here
        return f"no: {type(err).__name__} {err}"


def doctor(path: Path) -> str:
    code = "import sys; from pymcap_cli.cli import main; sys.exit(main())"
    out = subprocess.run([sys.executable, "-c", code, "doctor", "--format", "jsonl", str(path)],
                         capture_output=True, text=True)
    summary = [json.loads(line) for line in out.stdout.splitlines() if '"summary"' in line]
    return (f"{summary[0]['errors']} errors, {summary[0]['warnings']} warnings" if summary
            else out.stderr[-200:])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="bench seconds of stream")
    ap.add_argument("--repeat", type=int, default=3, help="runs per writer (median)")
    args = ap.parse_args()
    print(f"machine: {platform.node()} {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; load average before: {os.getloadavg()}")
    messages = stream(args.seconds)
    print(f"stream: {args.seconds:g} s at 1 kHz, {len(messages)} messages")
    with tempfile.TemporaryDirectory() as tmp:
        base = None
        for write in (write_archive_writer, write_foxglove):
            us, path = cpu_us_per_message(write, messages, Path(tmp), args.repeat)
            base = base or us
            print(f"{write.__name__:22s} {us:6.2f} µs CPU/message ({us / base:4.2f}× ArchiveWriter)"
                  f", {path.stat().st_size / 1e6:6.1f} MB; rosbags: {rosbags_reads(path)}; "
                  f"doctor: {doctor(path)}")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
