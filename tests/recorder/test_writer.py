"""ArchiveWriter: round trip through the official readers, metadata, splits, crash safety."""

from __future__ import annotations

import json
import logging
import math

import pytest

from valvebench.daq.events import event_text
from valvebench.daq.recorder import ArchiveError, ArchiveWriter, WriterOptions
from valvebench.daq.wire import (COMMAND, EVENT, SAMPLE, STATE, TRUTH, BenchKeys, Time,
                                 archive, codec_for_key)
from valvebench.daq.wire.messages import (AmplifierCommand, BenchEvent, BenchSample,
                                          ControllerState, SimTruth)

from .archive_check import decoded, salvage, summary_and_metadata, values

KEYS = BenchKeys("wtest")
T0 = 1_765_000_000_000_000_000


def one_of_each(i: int) -> list[tuple[str, bytes, object]]:
    """(key, payload, message) for every codec key, plus a JSON key."""
    stamp = Time.of_ns(T0 + 1000 * i)  # bench time 0 at T0
    sample = BenchSample(i, 1000 * i, stamp, T0 + i, 1e-4 * i, 2e6, 1e6, 0.1, i % 256, 1)
    msgs = [(KEYS.sample, SAMPLE, sample),
            (KEYS.command, COMMAND, AmplifierCommand(i, i, T0 + i, -0.25, True)),
            (KEYS.event, EVENT, BenchEvent(T0 + i, i, 1, 0.5, 7, 3, f"event {i} µ")),
            (KEYS.truth, TRUTH, SimTruth(1000 * i, stamp, *[float(j) + 0.5 for j in range(14)])),
            (KEYS.state, STATE, ControllerState(i, 1000 * i, stamp,
                                                *[math.pi * j for j in range(16)], 3))]
    out = [(key, codec.encode(m), m) for key, codec, m in msgs]
    metrics = {"period": i, "rms_m": 1e-5}
    return out + [(KEYS.metrics, json.dumps(metrics).encode(), metrics)]


def test_round_trip_decodes_every_channel_with_the_stored_schema(tmp_path):
    written = []
    with ArchiveWriter(tmp_path / "run.mcap", KEYS.bench_id) as w:
        for i in range(50):
            for key, payload, msg in one_of_each(i):
                w.write(key, payload, T0 + i * 1_000_000)
                written.append((key, msg))
    got = decoded(tmp_path / "run.mcap")
    for key in {k for k, _ in written}:
        expected = [m for k, m in written if k == key]
        assert len(got[key]) == len(expected)
        for g, m in zip(got[key], expected):
            if isinstance(m, dict):
                assert g == m
            else:
                assert g.version == codec_for_key(KEYS, key).version
                codec = codec_for_key(KEYS, key)
                assert codec.from_flat(values(g, codec.columns)) == m
    # each event once more as ROS 2's Log, for log viewers (decoded by mcap_ros2's decoder)
    events = [m for k, m in written if k == KEYS.event]
    assert len(got[KEYS.event_log]) == len(events)
    for log, event in zip(got[KEYS.event_log], events):
        assert (log.stamp.sec * 10**9 + log.stamp.nanosec, log.level, log.name, log.msg) == \
            (event.host_ns, logging.WARNING, "daq", event_text(event))
        assert log.msg.startswith("COMMAND_REJECTED code 3 (#1, sample") and "µ" in log.msg


def test_metadata_and_attachments(tmp_path):
    with ArchiveWriter(tmp_path, KEYS.bench_id) as w:
        w.set_run({"law": "adaptive", "law_params": {"k": 1.5}, "seed": 3, "host": "pc"})
        w.set_run({"law": "adaptive", "law_params": {"k": 1.5}, "seed": 3, "host": "pc"})
        w.attach("tuning.toml", b"[pid]\nkp = 1.0\n")
        w.write(KEYS.sample, SAMPLE.encode(BenchSample(0, 0, Time(0, 0), 0, 0, 0, 0, 0, 0, 0)), T0)
    (path,) = w.files
    assert path.name.startswith(f"{KEYS.bench_id}_") and path.name.endswith("_000.mcap")
    summary, meta, attachments = summary_and_metadata(path)
    assert summary is not None and summary.statistics.message_count == 1
    assert meta[archive.RUN_METADATA] == [{"law": "adaptive", "law_params": '{"k": 1.5}',
                                           "seed": "3", "host": "pc"}]
    (rec,) = meta[archive.RECORDER_METADATA]
    assert rec["bench_id"] == KEYS.bench_id and rec["split_index"] == "0"
    assert attachments == {"tuning.toml": b"[pid]\nkp = 1.0\n"}


@pytest.mark.parametrize("split", [{"split_size": 64 * 1024}, {"split_duration_s": 0.1}])
def test_split_files_each_carry_the_metadata(tmp_path, split):
    opts = WriterOptions(chunk_size=16 * 1024, **split)
    with ArchiveWriter(tmp_path, KEYS.bench_id, opts) as w:
        w.set_run({"law": "pid"})
        w.attach("profile.toml", b"x = 1\n")
        for i in range(2000):  # 0.5 s of log time at 4 kHz, ~300 kB
            for key, payload, _ in one_of_each(i)[:4]:
                w.write(key, payload, T0 + i * 250_000)
    assert len(w.files) >= 3
    total = 0
    for index, path in enumerate(w.files):
        summary, meta, attachments = summary_and_metadata(path)
        assert summary is not None
        total += summary.statistics.message_count
        assert meta[archive.RUN_METADATA] == [{"law": "pid"}]
        assert meta[archive.RECORDER_METADATA][0]["split_index"] == str(index)
        assert attachments == {"profile.toml": b"x = 1\n"}
    assert total == 8000 + 2000  # each event again as a Log


def test_open_chunk_reaches_the_disk_within_the_flush_interval(tmp_path):
    """Crash safety at the unit level: without close(), what was written up to one flush
    interval ago is readable from the file."""
    now = [0.0]
    opts = WriterOptions(chunk_size=1 << 20, flush_interval_s=0.25)
    w = ArchiveWriter(tmp_path / "open.mcap", KEYS.bench_id, opts, clock=lambda: now[0])
    w.set_run({"law": "pid"})
    for i in range(300):  # 0.3 s at 1 kHz of fake wall time
        now[0] = i * 1e-3
        w.write(KEYS.sample, SAMPLE.encode(BenchSample(i, 0, Time(0, 0), 0, 0, 0, 0, 0, 0, 0)),
                T0 + i)
    messages, meta, clean = salvage(tmp_path / "open.mcap")
    assert not clean and meta[archive.RUN_METADATA] == [{"law": "pid"}]
    assert len(messages[KEYS.sample]) == 251  # flushed at the write of t = 0.25 s
    now[0] = 0.6
    w.poll()  # idle: the rest goes out too
    assert len(salvage(tmp_path / "open.mcap")[0][KEYS.sample]) == 300
    w.close()


def test_unwritable_folder_is_named(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(ArchiveError, match="a_file/runs"):
        ArchiveWriter(blocker / "runs", KEYS.bench_id)


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match="compression"):
        WriterOptions(compression="gzip")


def test_record_command_names_an_unwritable_folder(tmp_path, capsys):
    from valvebench.daq.cli import main

    blocker = tmp_path / "a_file"
    blocker.write_text("")
    assert main(["record", "--out", str(blocker / "runs"), "--duration", "0"]) == 1
    assert f"error: cannot write archives to {blocker / 'runs'}" in capsys.readouterr().err
