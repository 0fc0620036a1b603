"""``valvebench run`` end to end: four processes over zenoh, archives, report; the archive's
metrics equal the offline simulation's for the same seed (lock-step)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from valvebench.analysis.batch import analyse
from valvebench.controller.compare import Scenario, run_one
from valvebench.daq.wire import SAMPLE, BenchKeys, archive

from ..recorder.archive_check import doctor, payloads, summary_and_metadata
from ..recorder.test_ros2_tools import assert_same_as_the_codecs, assert_stamps_are_log_times

DURATION_S = "4"


@pytest.mark.timeout(1800)  # a cap for a busy machine
def test_run_records_analyses_and_matches_offline(tmp_path):
    launched_ns = time.time_ns()
    proc = subprocess.run([sys.executable, "-m", "valvebench.daq.cli",
                           "run", "--laws", "pid,adaptive",
                           "--duration", DURATION_S, "--seed", "3", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=1700)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (folder,) = tmp_path.iterdir()
    assert "live analysis over zenoh: 2/2 runs give the same error band" in proc.stdout
    assert (folder / "report" / "report.md").is_file()
    assert sorted(p.name for p in folder.iterdir()) == ["adaptive", "live_metrics.json", "logs",
                                                         "pid", "report"]
    result = analyse([folder])
    assert [r.ok for r in result.results] == [True, True]
    for r in result.results:
        law = r.metrics["law"]
        offline = run_one(Scenario(laws=(law,), duration_s=float(DURATION_S)), law, 3)
        for key in ("error_band_m", "measured_error_band_m", "error_rms_m",
                    "dead_zone_lag_s", "reversal_dwell_s"):
            assert r.metrics[key] == offline[key], (law, key)
        assert r.row["watchdog_trips"] == 0 and r.row["seq_missing"] == 0
    live = json.loads((folder / "live_metrics.json").read_text())
    assert set(live) == {"pid", "adaptive"}
    for path in folder.glob("*/*.mcap"):
        check_with_other_tools(path, launched_ns)


def check_with_other_tools(path: Path, launched_ns: int) -> None:
    """A live lock-step archive: ROS 2's reader takes every message, an independent checker
    finds nothing, its timeline runs from the run's real start for its bench duration, and
    every sample, state and truth is logged at its own ``stamp``: the daq's origin + its
    ``stamp_ns``, the origin the recorder took off them."""
    keys = BenchKeys()
    assert assert_same_as_the_codecs(path, keys) > 3 * 1000 * int(DURATION_S)
    report = doctor(path)
    assert (report["errors"], report["warnings"]) == (0, 0), (path, report["findings"])
    summary, meta, _ = summary_and_metadata(path)
    (clock,) = meta[archive.CLOCK_METADATA]
    origin = int(clock["origin_ns"])
    stamps = [SAMPLE.decode(data).stamp_ns for data in payloads(path, keys.sample)]
    start, end = summary.statistics.message_start_time, summary.statistics.message_end_time
    assert launched_ns <= start <= origin + stamps[0]  # before the first sample: arrival times
    # the last message is logged at the bench's last time: the timeline is bench time, not
    # the longer wall time the lock-step took
    assert end == origin + max(stamps)
    assert assert_stamps_are_log_times(path, keys, origin) > 3 * 1000 * int(DURATION_S)
