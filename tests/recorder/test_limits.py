"""The recorder's memory bounds: payload size per key and the writer's queue."""

from __future__ import annotations

import logging
import threading

import pytest
import zenoh

from valvebench.daq.recorder.service import (JSON_MAX_PAYLOAD, OTHER_KEYS, RecorderLimits,
                                             RecorderService, default_max_payload)
from valvebench.daq.wire import EVENT, SAMPLE, BenchKeys, BenchSample, Time

from ..daq.benchsim import wait_for, wait_subscribed
from .archive_check import decoded


def sample(i: int) -> bytes:
    return SAMPLE.encode(BenchSample(i, 0, Time(0, 0), 0, 0, 0, 0, 0, 0, 0))


SAMPLE_BYTES = len(sample(0))  # 78


def test_default_limits_follow_the_message_types():
    assert default_max_payload(SAMPLE) == 1024  # 78-byte samples, at least 1 KiB
    assert default_max_payload(EVENT) == 1024 + 4096  # + room for the text
    assert default_max_payload(None) == JSON_MAX_PAYLOAD
    assert RecorderLimits(max_payload=10).payload_limit(SAMPLE) == 10
    for bad in ({"max_payload": 0}, {"max_keys": 0}, {"queue_messages": -1},
                {"queue_bytes": 1.5}):
        with pytest.raises(ValueError, match=f"{next(iter(bad))} must be a positive integer"):
            RecorderLimits(**bad)


def test_oversize_messages_are_dropped_counted_and_logged_once_per_key(
        zenoh_pair, tmp_path, caplog):
    service, client = zenoh_pair
    keys = BenchKeys("oversize")
    other = f"valvebench/{keys.bench_id}/anything/else"
    with caplog.at_level(logging.WARNING, logger="valvebench.daq.recorder.service"):
        with RecorderService(service, keys.bench_id, tmp_path) as rec:
            wait_subscribed(client, keys.all)
            block = zenoh.CongestionControl.BLOCK  # DROP, the default, may lose the large ones
            for i in range(3):
                client.put(keys.sample, sample(i), congestion_control=block)
                client.put(keys.sample, b"\x00" * 2000,  # > 1 KiB on a sample key
                           congestion_control=block)
                client.put(other, b"x" * (JSON_MAX_PAYLOAD + 1),  # one byte over, no codec
                           congestion_control=block)
            assert wait_for(lambda: rec.status()["total"] == 3
                            and sum(rec.status()["dropped"]["oversize"].values()) == 6)
    status = rec.status()
    assert status["dropped"] == {"oversize": {keys.sample: 3, other: 3}, "queue_full": {},
                                 "too_many_keys": {}}
    assert status["messages"] == {keys.sample: 3}
    assert status["max_backlog_bytes"] <= 3 * SAMPLE_BYTES
    warnings = [r for r in caplog.records if "dropped" in r.getMessage()]
    assert sorted(r.key for r in warnings) == sorted([keys.sample, other])
    assert [s.seq for s in decoded(rec.writer.path)[keys.sample]] == [0, 1, 2]


@pytest.mark.parametrize("bound", [{"queue_messages": 10}, {"queue_bytes": 10 * SAMPLE_BYTES}])
def test_the_writer_queue_never_exceeds_its_bound(zenoh_pair, tmp_path, bound):
    """The writer is held up while 200 samples arrive: at most the bound waits, the rest is
    dropped and counted; once it goes on, everything queued is written."""
    service, client = zenoh_pair
    keys = BenchKeys("queuebound")
    release = threading.Event()
    limits = RecorderLimits(**bound)
    with RecorderService(service, keys.bench_id, tmp_path, limits=limits) as rec:
        stamp = rec._stamp  # the writer thread's first step, outside its lock

        def held_up(*args) -> int | None:
            release.wait(10)
            return stamp(*args)

        rec._stamp = held_up
        try:
            wait_subscribed(client, keys.sample)
            pub = client.declare_publisher(keys.sample,
                                           congestion_control=zenoh.CongestionControl.BLOCK)
            for i in range(200):
                pub.put(sample(i))
            pub.undeclare()

            def accounted() -> int:
                s = rec.status()
                return s["backlog"] + sum(s["dropped"]["queue_full"].values())

            # one is in the writer's hands, taken before the last arrival (backlog 10) or
            # after it (9), as the threads happen to run
            assert wait_for(lambda: accounted() == 199, timeout=10), rec.status()
            status = rec.status()
            assert status["max_backlog"] <= 10 and status["max_backlog_bytes"] <= 10 * SAMPLE_BYTES
            assert status["backlog"] in (9, 10)
        finally:
            release.set()
        dropped = 199 - status["backlog"]  # the rest was written
        kept = 200 - dropped
        assert wait_for(lambda: rec.status()["total"] == kept, timeout=10)
    status = rec.status()
    assert status["dropped"]["queue_full"] == {keys.sample: dropped}
    assert status["max_backlog"] == 10
    seqs = [s.seq for s in decoded(rec.writer.path)[keys.sample]]
    assert len(seqs) == kept and seqs == sorted(seqs)


def test_keys_beyond_max_keys_are_dropped_and_counted(zenoh_pair, tmp_path):
    service, client = zenoh_pair
    keys = BenchKeys("manykeys")
    with RecorderService(service, keys.bench_id, tmp_path,
                         limits=RecorderLimits(max_keys=3)) as rec:
        wait_subscribed(client, keys.all)
        for i in range(10):
            client.put(f"valvebench/{keys.bench_id}/spam/{i}", b"{}")
        client.put(keys.sample, sample(0))  # the bench's own keys are always recorded
        client.put(keys.metrics, b"{}")
        assert wait_for(lambda: rec.status()["total"] + sum(
            rec.status()["dropped"]["too_many_keys"].values()) == 12)
    status = rec.status()
    assert len(status["messages"]) == 5 and status["messages"][keys.sample] == 1
    assert status["messages"][keys.metrics] == 1
    assert status["dropped"]["too_many_keys"] == {OTHER_KEYS: 7}


@pytest.mark.parametrize("option", ["--max-payload", "--max-keys", "--queue-messages",
                                    "--queue-bytes"])
def test_record_refuses_a_limit_that_is_not_a_positive_integer(option, capsys):
    from valvebench.daq.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(["record", option, "0"])
    assert exit_.value.code == 2
    assert f"argument {option}: '0' is not a positive integer" in capsys.readouterr().err
