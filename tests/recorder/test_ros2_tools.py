"""Archives that ROS 2 tools open: ``rosbags.highlevel.AnyReader`` reads offline and live-like
archives completely (ros2 profile, rosbag2's channel metadata, schemaless JSON channels)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.records import SummaryOffset
from mcap.stream_reader import StreamReader
from mcap.writer import Writer
from rosbags.highlevel import AnyReader

from valvebench.analysis.archive import read_run
from valvebench.analysis.recovery import recover
from valvebench.controller.compare import Scenario, run_tables
from valvebench.daq.recorder import ArchiveWriter
from valvebench.daq.recorder.summary import drop_empty_summary_offsets
from valvebench.daq.wire import BenchKeys, archive, codec_for_key

from .archive_check import doctor, stamps, summary_and_metadata, values
from .test_writer import KEYS, T0, one_of_each


def rosbags_messages(path: Path) -> dict[str, list[tuple[str, object]]]:
    """topic -> [(msgtype, message)] as rosbags reads them: ros2msg channels deserialized by
    the types it builds from the file's schemas, JSON channels as the raw bytes."""
    out: dict[str, list[tuple[str, object]]] = {}
    with AnyReader([path]) as reader:
        for conn in reader.connections:
            assert conn.ext.offered_qos_profiles == []  # "" in the file: the defaults
        for conn, _, raw in reader.messages():
            msg = raw if conn.msgtype == "__schemaless__" else reader.deserialize(raw,
                                                                                  conn.msgtype)
            out.setdefault(conn.topic, []).append((conn.msgtype, msg))
    return out


def assert_same_as_the_codecs(path: Path, keys: BenchKeys) -> int:
    """Every message rosbags deserializes has the codec's fields with the values of the stored
    bytes; returns how many there were."""
    got, n = rosbags_messages(path), 0
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == archive.PROFILE
        stored: dict[str, list[bytes]] = {}
        for _, channel, message in reader.iter_messages():
            stored.setdefault(channel.topic, []).append(message.data)
    assert set(got) == set(stored)
    for topic, payloads in stored.items():
        codec = codec_for_key(keys, topic)
        assert len(got[topic]) == len(payloads), topic
        for (msgtype, msg), data in zip(got[topic], payloads):
            if topic == keys.event_log:  # the events as ROS 2 logs: rosbags knows the type
                assert msgtype == "rcl_interfaces/msg/Log" and msg.name == "daq" and msg.msg
                continue
            if codec is None:
                assert msg == data and isinstance(json.loads(msg), dict)
                continue
            assert msgtype == codec.schema_name and msg.version == codec.version
            if "stamp" in codec.cls._fields:  # ROS 2's own type, by its name
                assert msg.stamp.__msgtype__ == "builtin_interfaces/msg/Time"
            fields = codec.from_flat(values(msg, codec.columns))
            assert codec.encode(fields) == data  # bytes: NaN fields compare too
            n += 1
    return n


def assert_stamps_are_log_times(path: Path, keys: BenchKeys, origin_ns: int) -> int:
    """Every sample, state and truth is logged at its own ``stamp``, which is ``origin_ns`` +
    its ``stamp_ns``; returns how many there were."""
    got = stamps(path, (keys.sample, keys.state, keys.truth))
    assert set(got) == {keys.sample, keys.state, keys.truth}
    for topic, rows in got.items():
        wrong = [r for r in rows if not r[0] == r[2] == origin_ns + r[1]]
        assert wrong == [], (topic, wrong[:3])
    return sum(map(len, got.values()))


def test_an_offline_archive_reads_in_rosbags_and_passes_the_checker(tmp_path):
    before = time.time_ns()
    run_tables(Scenario(laws=("pid",), profile="paper_sine", duration_s=0.2,
                        out=str(tmp_path)), "pid", 0)
    (path,) = tmp_path.glob("*.mcap")
    assert assert_same_as_the_codecs(path, BenchKeys()) > 4 * 150  # 4 channels at 1 kHz
    report = doctor(path)
    assert (report["errors"], report["warnings"]) == (0, 0), report["findings"]
    assert report["messages"] > 4 * 150
    # one clock: bench time 0 is when the run started, on the wall clock
    summary, meta, attachments = summary_and_metadata(path)
    (clock,) = meta[archive.CLOCK_METADATA]
    origin = int(clock["origin_ns"])
    assert before <= origin <= time.time_ns()
    assert meta[archive.RUN_METADATA][0]["started"] == clock["origin"]
    assert assert_stamps_are_log_times(path, BenchKeys(), origin) > 3 * 150
    assert summary.statistics.message_start_time == origin
    assert summary.statistics.message_end_time - origin == pytest.approx(0.2e9, abs=2e6)
    assert "tuning.toml" in attachments  # the files the run read, as a live run's


def test_rosbags_reads_a_live_archive_with_its_json_channels(tmp_path):
    """The recorder's layout: every codec key plus the JSON run descriptor and metrics."""
    path = tmp_path / "live.mcap"
    descriptor = {"law": "pid", "seed": 1}
    with ArchiveWriter(path, KEYS.bench_id) as w:
        w.write(KEYS.run, json.dumps(descriptor).encode(), T0)
        for i in range(40):
            for key, payload, _ in one_of_each(i):
                w.write(key, payload, T0 + i * 1_000_000)
    assert assert_same_as_the_codecs(path, KEYS) == 40 * 5
    with open(path, "rb") as f:  # the JSON channels have no schema (id 0), as the spec allows
        summary = make_reader(f).get_summary()
    json_channels = [c for c in summary.channels.values() if c.message_encoding == "json"]
    assert len(json_channels) == 2 and all(c.schema_id == 0 for c in json_channels)
    assert all(c.metadata == archive.CHANNEL_METADATA for c in summary.channels.values())
    run = read_run(path, channels=("sample", "event"))  # the project's readers too
    assert run.warnings == [] and run.descriptor == descriptor
    assert len(run.tables["sample"]) == 40 and len(run.tables["event"]) == 40
    recovered = recover(path, tmp_path / "recovered.mcap")
    assert recovered.gaps == [] and recovered.messages == 40 * 7 + 1  # events twice: as logs
    assert assert_same_as_the_codecs(tmp_path / "recovered.mcap", KEYS) == 40 * 5


@pytest.mark.parametrize("profile", ["", "ros2"])
def test_recover_keeps_the_profile_of_its_source(tmp_path, profile):
    """Old archives (empty profile) stay as they were; new ones stay ros2."""
    src = tmp_path / "src.mcap"
    with open(src, "wb") as f:
        w = Writer(f)
        w.start(profile=profile, library="old")
        w.finish()
    recover(src, tmp_path / "out.mcap")
    with open(tmp_path / "out.mcap", "rb") as f:
        assert make_reader(f).get_header().profile == profile


@pytest.mark.parametrize("attached", [{}, {"tuning.toml": b"[pid]\nkp = 1.0\n"}])
def test_the_checker_finds_nothing_with_or_without_attachments(tmp_path, attached):
    """mcap's writer indexes an empty attachment group (a Summary Offset the checker calls an
    error) unless ArchiveWriter drops it; the file and its recovered copy still read fully."""
    path = tmp_path / "run.mcap"
    with ArchiveWriter(path, KEYS.bench_id) as w:
        for name, data in attached.items():
            w.attach(name, data)
        for i in range(20):
            for key, payload, msg in one_of_each(i):
                w.write(key, payload, T0 + i * 1_000_000,
                        stamp_ns=getattr(msg, "stamp_ns", None))
    recover(path, tmp_path / "recovered.mcap")
    for copy in (path, tmp_path / "recovered.mcap"):
        report = doctor(copy)
        assert (report["errors"], report["warnings"]) == (0, 0), (copy, report["findings"])
        summary, meta, attachments = summary_and_metadata(copy)  # through the summary's index
        assert attachments == attached and summary.statistics.message_count == 20 * 7
        offsets = summary_offsets(copy)
        assert len(offsets) >= 4 and all(o.group_length > 0 for o in offsets), offsets
        assert assert_same_as_the_codecs(copy, KEYS) == 20 * 5
        run = read_run(copy, channels=("sample", "state"))
        assert run.warnings == [] and len(run.tables["sample"]) == len(run.tables["state"]) == 20


def summary_offsets(path: Path) -> list[SummaryOffset]:
    """The file's Summary Offset records, as mcap's stream reader finds them."""
    with open(path, "rb") as f:
        return [r for r in StreamReader(f).records if isinstance(r, SummaryOffset)]


def test_a_file_that_is_not_complete_mcap_is_refused_by_the_summary_rewrite(tmp_path):
    path = tmp_path / "cut.mcap"
    with ArchiveWriter(path, KEYS.bench_id) as w:
        w.write(KEYS.metrics, b"{}", T0)
    path.write_bytes(path.read_bytes()[:-3])
    with open(path, "r+b") as f, pytest.raises(ValueError, match="no footer"):
        drop_empty_summary_offsets(f)
