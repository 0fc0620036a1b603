"""analysis.batch and ``valvebench analyse``: rows per run, split files, bad files, the
side-by-side table, figures and report."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mcap.writer import Writer

from valvebench.analysis.archive import stream_run
from valvebench.analysis.batch import analyse, analyse_paths
from valvebench.analysis.run_analysis import flatten
from valvebench.analysis.run import MetricOptions, run_metrics, run_tables_to_signals
from valvebench.daq.cli import main
from valvebench.daq.wire import (EVENT, LEGACY, SAMPLE, STATE, TRUTH, BenchEvent, BenchKeys,
                                 EventKind, SimTruth)
from valvebench.daq.wire.archive import RECORDER_METADATA, RUN_METADATA

KEYS = BenchKeys("bench0")
CODECS = {"sample": (KEYS.sample, SAMPLE), "state": (KEYS.state, STATE),
          "truth": (KEYS.truth, TRUTH), "event": (KEYS.event, EVENT)}
LAW_CODES = {"pid": 1, "feedforward": 2, "adaptive": 3}
ORIGIN_NS = 1_798_000_000 * 10**9  # the wall-clock time of bench time 0


def synthetic_run(law: str = "adaptive", seed: int = 0, n: int = 4000,
                  drop: tuple[int, ...] = ()) -> dict[str, pd.DataFrame]:
    """Tables of a 1 kHz sine run (period 2 s) whose spool lags by a law-dependent delay and
    sticks a little at reversals; sample seqs in ``drop`` are lost."""
    rng = np.random.default_rng(seed)
    i = np.arange(n)
    t = i / 1000.0
    stamp = 5_000_000_000 + i * 1_000_000
    w = np.pi
    x_ref, v_ref = 2e-3 * np.sin(w * t), 2e-3 * w * np.cos(w * t)
    delay = {"pid": 0.02, "feedforward": 0.01, "adaptive": 0.004}[law]
    x_true = 2e-3 * np.sin(w * (t - delay)) + 3e-6 * np.sign(v_ref)
    v_true = np.gradient(x_true, t)
    x_meas = x_true + rng.normal(0, 5e-7, n)
    keep = ~np.isin(i, drop)
    sec, nanosec = np.divmod(ORIGIN_NS + stamp, 10**9)  # stamp: the wall-clock time
    wall = {"stamp.sec": sec.astype(np.int32), "stamp.nanosec": nanosec.astype(np.uint32)}
    sample = pd.DataFrame({"seq": i, "stamp_ns": stamp, **wall, "host_ns": stamp + 10,
                           "position_m": x_meas, "p_a_pa": 2.5e6, "p_b_pa": 2.4e6,
                           "pilot_current_a": 0.1, "alive": i % 256, "status": 1})[keep]
    decay = np.exp(-t)
    state = pd.DataFrame({
        "sample_seq": i, "stamp_ns": stamp, **wall, "x_ref_m": x_ref, "v_ref_m_s": v_ref,
        "x_hat_m": x_meas, "v_hat_m_s": v_true, "v_hat_var": 1e-10, "error_m": x_meas - x_ref,
        "eps_m_s": 0.0, "z0_hat_m": 0.0, "z1_hat_m": 0.0, "sigma0_hat_n_m": 1e6 * (1 - decay),
        "sigma1_hat_n_s_m": 2e3 * (1 - decay), "sigma_hat_n_s_m": 1e3 * (1 - decay),
        "friction_hat_n": 1.0 + 0.5 * decay, "force_n": 0.0, "current_a": 0.1, "compute_us": 20.0, "law": LAW_CODES[law]})[keep]
    truth = pd.DataFrame({"stamp_ns": stamp, **wall, "position_m": x_true, "velocity_m_s": v_true,
                          **{f: 1.0 for f in SimTruth._fields[4:]}})
    event = pd.DataFrame([BenchEvent(int(stamp[k]), k, j + 1, 0.0, EventKind.DEADLINE_MISS,
                                     0, "late") for j, k in enumerate((100, 900, 1500))])
    return {"sample": sample.reset_index(drop=True), "state": state.reset_index(drop=True),
            "truth": truth, "event": event}


def write_run(path: Path, tables: dict[str, pd.DataFrame], descriptor: dict,
              recorder: dict | None = None, codecs: dict | None = None) -> Path:
    """The tables as an archive of the daq.wire.archive layout (mcap's Writer, zstd),
    messages in time order; ``codecs[name]`` writes table ``name`` instead of its codec (an
    older wire version: the table has its columns)."""
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=16384)
        w.start(profile="ros2", library="test")
        if recorder:
            w.add_metadata(RECORDER_METADATA, {k: json.dumps(v) for k, v in recorder.items()})
        w.add_metadata(RUN_METADATA, {k: v if isinstance(v, str) else json.dumps(v)
                                      for k, v in descriptor.items()})
        records = []
        for order, (name, (key, codec)) in enumerate(CODECS.items()):
            codec = (codecs or {}).get(name, codec)
            cid = w.register_channel(key, "cdr", w.register_schema(codec.schema_name,
                                                                   "ros2msg", codec.schema))
            time_col = "host_ns" if name == "event" else "stamp_ns"
            for row in tables[name].itertuples(index=False):
                msg = codec.from_flat(row)
                records.append((getattr(msg, time_col), order, cid, codec.encode(msg)))
        for stamp, _, cid, payload in sorted(records):  # interleaved, as recorded
            w.add_message(cid, int(stamp), payload, int(stamp))
        w.finish()
    return path


def descriptor(law: str, seed: int, **extra) -> dict:
    return {"bench_id": "bench0", "law": law, "seed": seed, "profile": "sine_2s",
            "period_s": 0.001, "started": f"2026-12-13T00:0{seed}:00", **extra}


def expected(tables: dict[str, pd.DataFrame], opts=MetricOptions()) -> dict:
    return run_metrics(run_tables_to_signals(tables["state"], tables["sample"],
                                             tables["truth"]), opts)


def same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (np.isnan(a) and np.isnan(b))
    return a == b


def small_windows(monkeypatch, rows: int) -> None:
    """Read archives ``rows`` messages per channel at a time (about: a chunk at a time)."""
    monkeypatch.setattr("valvebench.analysis.archive.WINDOW_ROWS", rows)
    monkeypatch.setattr("valvebench.analysis._reader._BATCH", 1)  # every chunk a batch of its own,
    monkeypatch.setattr("valvebench.analysis._reader._AHEAD", 0)  # walked as soon as decompressed


def close(a, b) -> bool:
    """Equal, or for floats equal but for the last bits (sums over windows)."""
    if isinstance(a, float) and isinstance(b, float) and np.isfinite(a):
        return a == pytest.approx(b, rel=1e-11, abs=1e-300)
    return same(a, b)


@pytest.mark.parametrize("window_rows", [None, 257])
def test_metrics_of_an_archive_equal_run_metrics_on_its_tables(tmp_path, monkeypatch,
                                                               window_rows):
    """Read whole (one window) the figures are run_metrics' on the tables; read 257 messages
    at a time (16 windows, a few windows per reversal) the same but for the last bits of sums,
    the events exactly."""
    if window_rows:
        small_windows(monkeypatch, window_rows)
    tables = synthetic_run("adaptive", 1, drop=(2000, 2001, 2002))
    path = write_run(tmp_path / "run.mcap", tables, descriptor("adaptive", 1))
    opts = MetricOptions(dead_band_m=40e-6, dwell_threshold_m_s=2e-4, settle_s=1.0)
    result = analyse([path], opts)
    want = expected(tables, opts)
    (run,) = result.results
    assert run.ok and run.warnings == []
    if window_rows:
        windows = list(stream_run(path, window_rows=window_rows).windows())
        assert len(windows) >= 10
    for key, value in flatten(want).items():
        assert (close if window_rows else same)(run.row[key], value), key
    for key in ("dead_zone_lag_s", "reversal_dwell_s", "reversal_t_s", "error_band_m",
                "error_p1_m", "error_p99_m", "measured_dead_zone_lag_s"):
        assert run.metrics[key] == want[key]
    assert want["dead_zone_passages"] >= 3 and want["reversals"] >= 3
    row = result.runs.iloc[0]
    assert (row["law"], row["seed"], row["profile"], row["bench_id"]) == \
        ("adaptive", 1, "sine_2s", "bench0")
    assert row["dead_zone_lag_count"] == len(want["dead_zone_lag_s"])
    assert row["error_band_lo_m"] == want["error_band_m"][0]
    assert row["seq_missing"] == 3 and row["deadline_misses"] == 3
    assert row["watchdog_trips"] == 0
    assert row["duration_s"] == pytest.approx(3.999)


def test_an_archive_of_the_versions_before_the_stamp_analyses_the_same(tmp_path):
    """Samples, states and truth recorded before their ``stamp`` (their LEGACY codecs and
    schemas): the analysis reads them and every figure is the current archive's."""
    tables = synthetic_run("adaptive", 2, drop=(1500,))
    now = write_run(tmp_path / "run.mcap", tables, descriptor("adaptive", 2))
    older = {name: LEGACY[codec.schema_name][0] for name, (_, codec) in CODECS.items()
             if codec.schema_name in LEGACY}
    assert {name: c.version for name, c in older.items()} == {"sample": 1, "state": 2,
                                                              "truth": 1}
    old_tables = {n: t[list(older[n].columns)] if n in older else t for n, t in tables.items()}
    (tmp_path / "old").mkdir()
    before = write_run(tmp_path / "old" / "run.mcap", old_tables, descriptor("adaptive", 2),
                       codecs=older)
    (new,), (old,) = analyse([now]).results, analyse([before]).results
    assert new.ok and old.ok and old.warnings == new.warnings == []
    assert old.row.keys() == new.row.keys() and new.row["seq_missing"] == 1
    assert new.row["file"] != old.row["file"]  # the two files
    assert [k for k in new.row if k != "file" and not same(old.row[k], new.row[k])] == []


def test_a_bad_file_gives_an_error_row_and_the_batch_goes_on(tmp_path):
    write_run(tmp_path / "a_good.mcap", synthetic_run("pid", 0), descriptor("pid", 0))
    (tmp_path / "b_bad.mcap").write_text("not a recording")
    good = (tmp_path / "a_good.mcap").read_bytes()
    (tmp_path / "c_cut.mcap").write_bytes(good[:len(good) * 2 // 3])
    (tmp_path / "notes.txt").write_text("ignored: not .mcap")
    out = tmp_path / "runs.csv"
    runs = analyse_paths([tmp_path, tmp_path / "missing.mcap"], out)
    assert len(runs) == 4
    by_file = {Path(f).name: r for f, r in zip(runs["file"], runs.to_dict("records"))}
    assert pd.isna(by_file["a_good.mcap"]["error"])
    assert "is not an MCAP file" in by_file["b_bad.mcap"]["error"]
    assert "no such file" in by_file["missing.mcap"]["error"]
    cut = by_file["c_cut.mcap"]  # a truncated copy of the same run: analysed to the damage
    assert pd.isna(cut["error"]) and cut["warnings"] == 1
    assert 0 < cut["samples"] < by_file["a_good.mcap"]["samples"]
    assert len(pd.read_csv(out)) == 4


@pytest.mark.parametrize("window_rows", [None, 500])
def test_split_files_are_one_run(tmp_path, monkeypatch, window_rows):
    if window_rows:
        small_windows(monkeypatch, window_rows)
    tables = synthetic_run("feedforward", 2)
    half = {k: (v.iloc[:2100], v.iloc[2100:]) for k, v in tables.items()
            if k != "event"}
    half["event"] = (tables["event"], tables["event"].iloc[:0])
    d = descriptor("feedforward", 2)
    for k in (1, 0):  # written in reverse order: the split index orders them
        write_run(tmp_path / f"z{1 - k}.mcap", {n: p[k] for n, p in half.items()}, d,
                  recorder={"split_index": k, "started": "20261213T000000Z"})
    write_run(tmp_path / "other.mcap", tables, descriptor("pid", 2))
    result = analyse([tmp_path])
    assert len(result.results) == 2
    split = next(r for r in result.results if r.row["law"] == "feedforward")
    assert [Path(f).name for f in split.files] == ["z1.mcap", "z0.mcap"]
    assert split.row["samples"] == 4000
    want = expected(tables)
    assert split.metrics["dead_zone_lag_s"] == want["dead_zone_lag_s"]
    assert close(split.row["error_rms_m"], want["error_rms_m"])


def test_controllers_side_by_side(tmp_path):
    for law in ("pid", "adaptive"):
        for seed in (0, 1):
            write_run(tmp_path / f"{law}_{seed}.mcap", synthetic_run(law, seed, n=3000),
                      descriptor(law, seed))
    result = analyse([tmp_path])
    table = result.by_law
    assert list(table.columns) == ["adaptive", "pid"]
    assert table.loc[("runs", "count"), "pid"] == 2
    rms = result.runs.groupby("law")["error_rms_m"]
    assert table.loc[("error_rms_m", "max"), "pid"] == rms.max()["pid"]
    mean = table.loc[("error_rms_m", "mean")]
    assert mean["adaptive"] == pytest.approx(rms.mean()["adaptive"])
    assert mean["adaptive"] < mean["pid"]


def test_cli_json_report_figures_and_exit_codes(tmp_path, capsys):
    write_run(tmp_path / "run.mcap", synthetic_run("adaptive", 0), descriptor("adaptive", 0))
    (tmp_path / "bad.mcap").write_bytes(b"\x89MCAX garbage")
    report = tmp_path / "report"
    code = main(["analyse", str(tmp_path), "--json", "--report", str(report),
                 "--out", str(tmp_path / "runs.parquet"), "--dead-band", "4e-5"])
    captured = capsys.readouterr()
    assert code == 0
    data = json.loads(captured.out)
    good = next(r for r in data["runs"] if r.get("law") == "adaptive")
    assert isinstance(good["dead_zone_lag_s"], list) and good["dead_zone_band_m"] == 4e-5
    assert good["descriptor"]["profile"] == "sine_2s"
    assert "adaptive" in data["by_law"]
    assert "error: " in captured.err and "bad.mcap is not an MCAP file" in captured.err
    names = sorted(p.name for p in (report / "figures").iterdir())
    assert names == ["run_error.png", "run_estimates.png", "run_response.png"]
    assert (report / "figures" / "run_response.png").read_bytes()[:4] == b"\x89PNG"
    md = (report / "report.md").read_text()
    assert "Controllers side by side" in md and "figures/run_error.png" in md
    assert "bad.mcap" in md and "<table>" in (report / "report.html").read_text()
    assert len(pd.read_parquet(tmp_path / "runs.parquet")) == 2

    assert main(["analyse", str(tmp_path / "bad.mcap")]) == 2
    assert main(["analyse", str(tmp_path / "run.mcap"), "--out", "x.txt"]) == 2
    out = capsys.readouterr()
    assert "1 run(s): 0 analysed, 1 failed" in out.out


def test_progress_bar_on_batches(tmp_path):
    import io

    from valvebench.analysis.cli import ProgressBar

    for seed in (0, 1, 2):
        write_run(tmp_path / f"r{seed}.mcap", synthetic_run("pid", seed, n=2500),
                  descriptor("pid", seed))
    stream = io.StringIO()
    analyse([tmp_path], progress=ProgressBar(stream, width=10))
    text = stream.getvalue()
    assert "[..........] 0/3 r0.mcap" in text and "[##########] 3/3" in text
    assert text.endswith("\n") and text.count("\n") == 1


def test_workers_give_the_results_of_one(tmp_path, capsys):
    """Four runs and a bad file on two worker processes: the same rows, in the same order,
    with the same warnings, as one after the other; the CLI takes --workers."""
    for seed, law in enumerate(("pid", "feedforward", "adaptive", "adaptive")):
        write_run(tmp_path / f"run{seed}.mcap", synthetic_run(law, seed), descriptor(law, seed))
    (tmp_path / "run9.mcap").write_text("not a recording")
    one, two = analyse([tmp_path], workers=1), analyse([tmp_path], workers=2)
    pd.testing.assert_frame_equal(one.runs, two.runs)
    assert [r.warnings for r in one.results] == [r.warnings for r in two.results]
    assert two.runs["error"].notna().sum() == 1 and len(two.runs) == 5
    assert main(["analyse", str(tmp_path), "--workers", "2", "--json", "--no-progress"]) == 0
    assert len(json.loads(capsys.readouterr().out)["runs"]) == 5
    with pytest.raises(SystemExit) as bad:
        main(["analyse", str(tmp_path), "--workers", "0"])
    assert bad.value.code == 2 and "at least 1 worker" in capsys.readouterr().err


def test_the_table_has_one_schema_whatever_the_batch(tmp_path):
    """A batch with a failed file and one without: every shared column has one dtype, the
    identity columns come first, and the Parquet files of both concatenate."""
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    write_run(a / "run0.mcap", synthetic_run("pid", 0), descriptor("pid", 0))
    write_run(b / "run1.mcap", synthetic_run("adaptive", 1), descriptor("adaptive", 1))
    (b / "bad.mcap").write_text("not a recording")
    one, two = analyse([a]).runs, analyse([b]).runs
    assert list(one.columns[:8]) == ["file", "bench_id", "law", "profile", "started",
                                     "software", "tuning_sha256", "error"]
    assert dict(one.dtypes) == {c: two.dtypes[c] for c in one.columns}
    assert one["error"].dtype == "string" and one["seed"].dtype == "Int64"
    assert one["error_rms_m"].dtype == "float64" and one["dead_zone_passages"].dtype == "Int64"
    assert one["started"].iloc[0] == "2026-12-13T00:00:00"
    for name, table in (("one", one), ("two", two)):
        table.to_parquet(tmp_path / f"{name}.parquet", index=False)
    both = pd.concat([pd.read_parquet(tmp_path / f"{n}.parquet") for n in ("one", "two")])
    assert len(both) == 3 and both["error"].notna().sum() == 1
