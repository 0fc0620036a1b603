"""Archives for the reader's tests (test_archive.py, test_archive_damage.py): a run's messages,
written with mcap's own Writer in the daq.wire.archive layout, and the tables mcap's reader and
the codecs give for them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from valvebench.daq.wire import (EVENT, SAMPLE, STATE, TRUTH, BenchEvent, BenchKeys, BenchSample,
                                 ControllerState, SimTruth, Time)
from valvebench.daq.wire.archive import JSON_SCHEMA, RECORDER_METADATA, RUN_METADATA


KEYS = BenchKeys("rig-7")
ORIGIN_NS = 1_798_000_000 * 10**9  # the wall-clock time of bench time 0
CODECS = {KEYS.sample: SAMPLE, KEYS.state: STATE, KEYS.truth: TRUTH, KEYS.event: EVENT}
NAMES = {KEYS.sample: "sample", KEYS.state: "state", KEYS.truth: "truth", KEYS.event: "event"}
DESCRIPTOR = {"bench_id": "rig-7", "law": "adaptive", "seed": 3, "profile": "paper_sine",
              "law_params": {"gamma": [1.0, 2.0]}}


def messages(n: int, t0_ns: int = 1_000_000_000) -> list[tuple[str, object]]:
    """(key, message) of ``n`` bench periods: sample, state, truth; an event every 100."""
    out = []
    for i in range(n):
        stamp = t0_ns + i * 1_000_000
        x = 1e-3 * np.sin(i / 50.0)
        wall = Time.of_ns(ORIGIN_NS + stamp)
        out.append((KEYS.sample, BenchSample(i, stamp, wall, stamp + 7, x + 1e-7, 2.5e6, 2.4e6,
                                             0.1 * i, i % 256, 1)))
        out.append((KEYS.state, ControllerState(
            i, stamp, wall, x, 0.02 * np.cos(i / 50.0), x, 0.0, 1e-9, 1e-7, 0.0, float("nan"),
            0.0, 1e6 + i, 2e3, 1e3, 4.0, 3.0, 0.1, 12.5, 3)))
        out.append((KEYS.truth, SimTruth(stamp, wall, x, 0.0, 1e-6, 5.0, 6.0, *[float(i)] * 9)))
        if i % 100 == 0:
            out.append((KEYS.event, BenchEvent(stamp, i, i // 100 + 1, 0.5, 11, 0,
                                               f"deadline miss {i}")))
    return out


def write_archive(path: Path, msgs, *, compression=CompressionType.ZSTD, chunk_size=4096,
                  descriptor=DESCRIPTOR, chunking=True, recorder=None) -> Path:
    """A run archive laid out as daq.wire.archive says, written with mcap's Writer."""
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=chunk_size, compression=compression, use_chunking=chunking)
        w.start(profile="ros2", library="test")
        ids = {}
        for key, codec in CODECS.items():
            sid = w.register_schema(codec.schema_name, "ros2msg", codec.schema)
            ids[key] = w.register_channel(key, "cdr", sid)
        jid = w.register_channel(KEYS.run, "json",
                                 w.register_schema("run", "jsonschema", JSON_SCHEMA))
        w.add_message(jid, 1, json.dumps({**descriptor, "from_channel": True}).encode(), 1)
        for j, (key, msg) in enumerate(msgs):
            w.add_message(ids[key], 10 + j, CODECS[key].encode(msg), 10 + j, sequence=j)
        if descriptor:
            w.add_metadata(RUN_METADATA, {k: v if isinstance(v, str) else json.dumps(v)
                                          for k, v in descriptor.items()})
        if recorder:
            w.add_metadata(RECORDER_METADATA, recorder)
        w.finish()
    return path


def official(path: Path, without: tuple[int, int] | None = None) -> dict[str, pd.DataFrame]:
    """Tables through mcap's own reader and the codecs' decode; ``without``: leave out the
    messages logged in that (start, end) span (a chunk's: every log time here is unique)."""
    rows = {n: [] for n in NAMES.values()}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if without and without[0] <= message.log_time <= without[1]:
                continue
            if channel.topic in CODECS:
                rows[NAMES[channel.topic]].append(CODECS[channel.topic].decode(message.data))
    by_name = {NAMES[k]: c for k, c in CODECS.items()}
    return {n: pd.DataFrame.from_records([by_name[n].flat(m) for m in r],
                                         columns=list(by_name[n].columns))
            for n, r in rows.items()}


def assert_same(got: pd.DataFrame, ref: pd.DataFrame) -> None:
    assert list(got.columns) == list(ref.columns)
    assert len(got) == len(ref)
    for col in ref.columns:
        a, b = got[col].to_numpy(), ref[col].to_numpy()
        if a.dtype.kind == "f":
            np.testing.assert_array_equal(a, b.astype(float))  # NaN == NaN here
        else:
            assert a.tolist() == b.tolist(), col
