"""RecorderService in this process: run descriptors, bad payloads, the real daq sample flow."""

from __future__ import annotations

import json
import logging
import time

from mcap.reader import make_reader

from valvebench.daq.config import load_bench_config
from valvebench.daq.recorder.service import RecorderService
from valvebench.daq.service import DaqService
from valvebench.daq.wire import LEGACY, SAMPLE, TRUTH, BenchKeys, archive

from ..daq.benchsim import Collector, wait_for, wait_subscribed
from .archive_check import decoded, summary_and_metadata


def test_run_descriptor_from_query_and_put_goes_into_the_metadata(zenoh_pair, tmp_path):
    service, client = zenoh_pair
    keys = BenchKeys("runmeta")
    tuning = tmp_path / "tuning.toml"
    tuning.write_text('base = "b.toml"\n[pid]\nkp = 2.0\n')
    base = tmp_path / "b.toml"  # a layered tuning (controller.tuning): its base comes along
    base.write_text("[pid]\nkp = 1.0\n")
    first = {"law": "adaptive", "law_params": {"gamma": 0.5}, "tuning_file": str(tuning),
             "tuning_base_file": str(base)}
    queryable = client.declare_queryable(
        keys.run, lambda q: q.reply(keys.run, json.dumps(first)))
    # the recorder asks once, at start: the queryable must be visible from its session first
    assert wait_for(lambda: any(r.ok for r in service.get(keys.run, timeout=1.0)))
    rec = RecorderService(service, keys.bench_id, tmp_path / "out").start()
    try:
        wait_subscribed(client, keys.run)
        # the token is declared after the subscriber and may reach the client a moment later
        assert wait_for(lambda: list(client.liveliness().get(keys.alive("recorder"),
                                                             timeout=1.0)))
        assert wait_for(lambda: len(rec.attachments) == 2)
        client.put(keys.run, json.dumps({"law": "pid", "seed": 7}))
        assert wait_for(lambda: rec.messages[keys.run] == 1)
    finally:
        rec.close()
        queryable.undeclare()
    summary, meta, attachments = summary_and_metadata(rec.writer.path)
    assert meta[archive.RUN_METADATA] == [
        {"law": "adaptive", "law_params": '{"gamma": 0.5}', "tuning_file": str(tuning),
         "tuning_base_file": str(base)},
        {"law": "pid", "seed": "7"}]
    assert attachments == {"tuning.toml": b'base = "b.toml"\n[pid]\nkp = 2.0\n',
                           "tuning_base.toml": b"[pid]\nkp = 1.0\n"}
    assert decoded(rec.writer.path)[keys.run] == [{"law": "pid", "seed": 7}]


def test_undecodable_payload_is_stored_as_it_arrived_counted_and_logged_once(
        zenoh_pair, tmp_path, caplog):
    service, client = zenoh_pair
    keys = BenchKeys("badpayload")
    bad = [b"\x00\x01\x00\x00\x09garbage", b"", b"short"]
    with caplog.at_level(logging.WARNING, logger="valvebench.daq.recorder.service"):
        with RecorderService(service, keys.bench_id, tmp_path) as rec:
            wait_subscribed(client, keys.sample)
            for payload in bad:
                client.put(keys.sample, payload)
            assert wait_for(lambda: rec.messages[keys.sample] == 3)
    assert rec.status()["undecodable"] == {keys.sample: 3}
    warnings = [r for r in caplog.records if "undecodable" in r.getMessage()]
    assert len(warnings) == 1 and warnings[0].key == keys.sample
    with open(rec.writer.path, "rb") as f:
        stored = [m.data for _, c, m in make_reader(f).iter_messages() if c.topic == keys.sample]
    assert stored == bad


def test_records_the_real_daq_sample_flow(zenoh_pair, channel, tmp_path):
    """DaqService with the simulated bench (real time, 1 kHz) → zenoh → recorder → MCAP."""
    service, client = zenoh_pair
    started_ns = time.time_ns()
    cfg = load_bench_config(None, **{"bus.channel": channel, "bench_id": "daqflow"})
    keys = BenchKeys(cfg.bench_id)
    with RecorderService(client, keys.bench_id, tmp_path) as rec:
        probe = Collector(client, keys.sample, SAMPLE)
        with DaqService(cfg, service) as daq:
            wait_subscribed(service, keys.sample)
            probe.get(timeout=10)
            # readiness, not a guessed duration: a busy machine delivers 1 kHz more slowly
            assert wait_for(lambda: rec.messages[keys.sample] >= 1000
                            and rec.messages[keys.truth] >= 1000, timeout=60)
        probe.close()
        assert wait_for(lambda: rec.status()["backlog"] == 0)
    got = decoded(rec.writer.path)
    seqs = [s.seq for s in got[keys.sample]]
    assert len(seqs) >= 1000 and seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    assert len(got[keys.truth]) >= 1000
    assert got[keys.event]  # SERVICE_START / SERVICE_STOP
    with open(rec.writer.path, "rb") as f:  # one clock: log time = origin + bench stamp
        reader = make_reader(f)
        (clock,) = [m.metadata for m in reader.iter_metadata() if m.name == archive.CLOCK_METADATA]
        origin = int(clock["origin_ns"])
        assert started_ns < origin == daq.origin.ns < time.time_ns()  # the daq's clock
        for _, channel, message in reader.iter_messages(topics=[keys.sample, keys.truth]):
            msg = (SAMPLE if channel.topic == keys.sample else TRUTH).decode(message.data)
            assert message.log_time == origin + msg.stamp_ns == msg.stamp.ns
            assert message.publish_time == message.log_time


def test_messages_of_an_older_wire_version_are_recorded_on_their_arrival_clock(
        zenoh_pair, tmp_path):
    """An older daq's samples (no ``stamp``): stored as they came, not counted undecodable,
    the clock anchored at the first one's arrival minus its bench time."""
    service, client = zenoh_pair
    keys = BenchKeys("oldsamples")
    (v1,) = LEGACY[SAMPLE.schema_name]
    payloads = [v1.encode(v1.cls(i, 5 * 10**9 + i * 10**6, 0, 1e-3, 2e6, 1e6, 0.1, i, 1))
                for i in range(20)]
    with RecorderService(service, keys.bench_id, tmp_path) as rec:
        wait_subscribed(client, keys.sample)
        before = time.time_ns()
        for payload in payloads:
            client.put(keys.sample, payload)
        assert wait_for(lambda: rec.messages[keys.sample] == 20)
        after = time.time_ns()
    assert rec.status()["undecodable"] == {}
    with open(rec.writer.path, "rb") as f:
        logged = [(m.log_time, m.data) for _, c, m in make_reader(f).iter_messages()
                  if c.topic == keys.sample]
    assert [data for _, data in logged] == payloads
    origins = {t - v1.decode(data).stamp_ns for t, data in logged}
    (origin,) = origins
    assert before - 5 * 10**9 <= origin <= after - 5 * 10**9
