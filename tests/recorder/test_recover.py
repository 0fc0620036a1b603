"""``valvebench recover``: crashed and damaged archives → indexed files every reader opens."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest
from mcap.reader import make_reader

from valvebench.analysis.archive import ArchiveError, read_run
from valvebench.analysis.recover import add_subparser
from valvebench.analysis.recovery import RECOVERY_METADATA, recover
from valvebench.daq.recorder import ArchiveWriter, WriterOptions
from valvebench.daq.wire import SAMPLE, BenchKeys, BenchSample, Time, archive

from ..daq.benchsim import wait_subscribed
from .archive_check import decoded, summary_and_metadata
from .streams import publish

BENCH_CONFIG = Path(__file__).parents[2] / "deploy" / "bench.example.toml"
KEYS = BenchKeys("recov")


def official_messages(path: Path) -> int:
    """Messages mcap's default reader gives for ``path`` (0 if it gives up on the file)."""
    with open(path, "rb") as f:
        try:
            return sum(1 for _ in make_reader(f).iter_messages())
        except Exception:  # noqa: BLE001 - whatever it raises, it read nothing
            return 0


def command(*argv: str) -> int:
    """``valvebench recover ARGV`` through its subparser, in this process."""
    parser = argparse.ArgumentParser()
    add_subparser(parser.add_subparsers())
    args = parser.parse_args(["recover", *argv])
    return args.func(args)


def cut_archive(path: Path, n: int = 2000, keep: float = 0.7) -> Path:
    """An ArchiveWriter archive of ``n`` samples cut at ``keep`` of its size, as a crash
    leaves it (no summary)."""
    with ArchiveWriter(path, KEYS.bench_id, WriterOptions(chunk_size=4096)) as w:
        w.set_run({"law": "pid"})
        for i in range(n):
            w.write(KEYS.sample, SAMPLE.encode(BenchSample(i, 0, Time(0, 0), 0, 0, 0, 0, 0, 0, 0)),
                    10 + i)
    data = path.read_bytes()
    path.write_bytes(data[:int(keep * len(data))])
    return path


def test_recover_makes_a_sigkilled_recording_readable_by_the_official_reader(
        bench_session, recorder, tmp_path, capsys):
    session, endpoint = bench_session
    keys = BenchKeys("recovkill")
    proc = recorder(endpoint, keys.bench_id, "--bench-config", str(BENCH_CONFIG))
    wait_subscribed(session, keys.sample, timeout=60)  # start-up: slow on a loaded machine
    session.put(keys.run, json.dumps({"law": "adaptive", "seed": 4}))
    publish(session, keys, 1.5, full=True)
    proc.kill()
    proc.wait(timeout=10)
    (path,) = (tmp_path / "out").glob("recovkill_*.mcap")
    killed = path.read_bytes()
    assert official_messages(path) == 0  # no summary: the default reader finds nothing
    ours = read_run(path, channels=("sample", "truth", "state", "command")).tables

    assert command(str(path)) == 0
    target = path.with_name(path.name.replace(".mcap", ".recovered.mcap"))
    assert f"{path} -> {target}: " in capsys.readouterr().out
    assert path.read_bytes() == killed  # the input is left as it was
    summary, meta, attachments = summary_and_metadata(target)
    assert summary is not None and summary.chunk_indexes and summary.statistics
    assert meta[archive.RUN_METADATA] == [{"law": "adaptive", "seed": "4"}]
    assert meta[archive.RECORDER_METADATA][0]["bench_id"] == keys.bench_id
    assert json.loads(meta[RECOVERY_METADATA][0]["complete"]) is False
    assert attachments == {"bench_config.toml": BENCH_CONFIG.read_bytes()}
    got = decoded(target)
    for name in ("sample", "truth", "state", "command"):
        key = getattr(keys, name)
        assert len(got[key]) == len(ours[name]) > 500, name
    seqs = [s.seq for s in got[keys.sample]]
    assert seqs == ours["sample"]["seq"].tolist() == list(range(len(seqs)))
    assert read_run(target).warnings == []


def test_recover_skips_a_damaged_chunk_and_keeps_the_rest(tmp_path):
    path = tmp_path / "whole.mcap"
    with ArchiveWriter(path, KEYS.bench_id, WriterOptions(chunk_size=4096)) as w:
        for i in range(3000):
            w.write(KEYS.sample, SAMPLE.encode(BenchSample(i, 0, Time(0, 0), 0, 0, 0, 0, 0, 0, 0)),
                    10 + i)
    with open(path, "rb") as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    k = chunks[len(chunks) // 2]
    raw = bytearray(path.read_bytes())
    raw[k.chunk_start_offset + k.chunk_length // 2] ^= 0xFF
    path.write_bytes(bytes(raw))
    report = recover(path, tmp_path / "fixed.mcap")
    assert report.complete and [g.offset for g in report.gaps] == [k.chunk_start_offset]
    assert "chunk skipped" in report.describe()
    lost = range(k.message_start_time - 10, k.message_end_time - 10 + 1)
    seqs = [s.seq for s in decoded(tmp_path / "fixed.mcap")[KEYS.sample]]
    assert seqs == [i for i in range(3000) if i not in lost] and report.messages == len(seqs)


def test_out_folder_in_place_and_refusals(tmp_path, capsys):
    a, b = cut_archive(tmp_path / "a.mcap"), cut_archive(tmp_path / "b.mcap", keep=0.5)
    n_a = len(read_run(a).tables["sample"])
    assert command(str(a), str(b), "--out", str(tmp_path / "fixed")) == 0
    for name in ("a.mcap", "b.mcap"):
        assert official_messages(tmp_path / "fixed" / name) > 0
    assert command(str(a), "--out", str(tmp_path / "one.mcap")) == 0
    assert official_messages(tmp_path / "one.mcap") == n_a

    capsys.readouterr()
    assert command(str(a), "--out", str(tmp_path / "one.mcap")) == 2  # would overwrite
    assert "one.mcap exists" in capsys.readouterr().err
    assert command(str(a), "--out", str(tmp_path / "one.mcap"), "--force") == 0
    assert command(str(a), "--out", str(a)) == 2
    assert "use --in-place" in capsys.readouterr().err

    text = tmp_path / "notes.mcap"
    text.write_text("not a recording\n")
    assert command(str(text), str(b)) == 2  # b is still recovered
    err = capsys.readouterr().err
    assert f"error: {text} is not an MCAP file" in err
    assert text.read_text() == "not a recording\n" and (tmp_path / "b.recovered.mcap").exists()
    assert not list(tmp_path.glob(".*recovering"))  # no temporary file left behind

    assert command(str(a), "--in-place") == 0
    assert official_messages(a) == n_a and read_run(a).warnings == []
    with pytest.raises(ArchiveError, match="cannot open"):
        recover(tmp_path / "absent.mcap", tmp_path / "x.mcap")


def test_a_damaged_attachment_is_left_out_and_named(tmp_path):
    path = tmp_path / "att.mcap"
    with ArchiveWriter(path, KEYS.bench_id) as w:
        w.attach("good.toml", b"a = 1\n")
        w.attach("bad.toml", b"damaged = 'soon'\n")
        w.write(KEYS.sample, sample_payload := SAMPLE.encode(BenchSample(7, 0, Time(0, 0), 0, 0,
                                                                       0, 0, 0, 0, 0)), 10)
    raw = bytearray(path.read_bytes())
    raw[raw.find(b"damaged = 'soon'")] ^= 0x01
    path.write_bytes(bytes(raw))
    report = recover(path, tmp_path / "fixed.mcap")
    assert "attachment 'bad.toml': CRC mismatch" in report.describe()
    _, _, attachments = summary_and_metadata(tmp_path / "fixed.mcap")
    assert attachments == {"good.toml": b"a = 1\n"}
    with open(tmp_path / "fixed.mcap", "rb") as f:
        assert [m.data for _, _, m in make_reader(f).iter_messages()] == [sample_payload]
