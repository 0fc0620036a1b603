"""Live analysis: window and run metrics from a stream of controller states."""

from __future__ import annotations

import math

import numpy as np
import pytest

from valvebench.analysis.live import LiveAnalysis
from valvebench.analysis.run import MetricOptions
from valvebench.daq.wire import ControllerState, SimTruth, Time


def state(k: int, x_ref: float, v_ref: float, err: float) -> ControllerState:
    nan = math.nan
    return ControllerState(k, k * 1_000_000, Time.of_ns(k * 1_000_000), x_ref, v_ref,
                           x_ref + err, v_ref, 0.0, err, nan,
                           nan, nan, nan, nan, nan, nan, 0.0, 0.0, 1.0, 3)


def truth(k: int, x: float, v: float) -> SimTruth:
    return SimTruth(k * 1_000_000, Time.of_ns(k * 1_000_000), x, v, *([0.0] * 12))


def test_windows_and_run_metrics_from_states_and_truth():
    out = []
    live = LiveAnalysis(out.append, window_s=10.0, opts=MetricOptions(settle_s=2.0))
    w = 0.1 * math.pi
    for k in range(25_000):  # 25 s at 1 kHz
        t = k * 1e-3
        x_ref, v_ref = 7.5e-3 * math.sin(w * t), 7.5e-3 * w * math.cos(w * t)
        live.on_truth(truth(k, x_ref + 3e-6, v_ref))  # true error: a constant 3 µm
        live.on_state(state(k, x_ref, v_ref, 5e-6 if k % 2 else -5e-6))  # measured: ±5 µm
    live.end_run()
    kinds = [m["kind"] for m in out]
    assert kinds == ["window", "window", "run"]
    run = out[-1]
    assert run["ground_truth"] is True
    assert run["error_band_m"] == pytest.approx([3e-6, 3e-6], abs=1e-12)
    assert run["measured_error_band_m"] == pytest.approx([-5e-6, 5e-6], abs=1e-12)
    assert out[0]["t_s"] == pytest.approx([0.0, 10.0], abs=2e-3)
    assert np.isfinite(run["error_rms_m"])


def test_without_ground_truth_the_measured_figures_lead():
    out = []
    live = LiveAnalysis(out.append, window_s=100.0, opts=MetricOptions(settle_s=0.5))
    for k in range(3000):
        live.on_state(state(k, 1e-3 * k * 1e-3, 1e-3, 2e-6))
    live.end_run()
    (run,) = out
    assert run["ground_truth"] is False
    assert run["error_band_m"] == pytest.approx([2e-6, 2e-6], abs=1e-12)


def test_a_restarted_bench_time_ends_the_run_and_starts_a_new_one():
    out = []
    live = LiveAnalysis(out.append, window_s=100.0, opts=MetricOptions(settle_s=0.5))
    for run_error in (2e-6, 4e-6):  # two runs, the second from a restarted daq (stamps from 0)
        for k in range(3000):
            live.on_truth(truth(k, 1e-6 * k + run_error, 1e-3))
            live.on_state(state(k, 1e-6 * k, 1e-3, run_error))
    live.end_run()
    assert [m["kind"] for m in out] == ["run", "run"]
    assert [m["ground_truth"] for m in out] == [True, True]
    assert out[0]["error_band_m"] == pytest.approx([2e-6, 2e-6], abs=1e-12)
    assert out[1]["error_band_m"] == pytest.approx([4e-6, 4e-6], abs=1e-12)


def test_a_long_run_holds_a_window_not_the_run():
    """Truth 30 ms ahead of the states (another link), 1 s windows over 30 s: the run's
    figures are those of the whole run (truth throughout), and the rows held stay about a
    window's, not the run's."""
    out: list[dict] = []
    live = LiveAnalysis(out.append, window_s=1.0, opts=MetricOptions(settle_s=2.0))
    w, lead, held = 0.1 * math.pi, 30, 0
    for k in range(30_000 + lead):
        if k < 30_000:
            t = k * 1e-3
            x_ref = 7.5e-3 * math.sin(w * t)
            live.on_truth(truth(k, x_ref + 3e-6 * math.sin(7 * t), 7.5e-3 * w * math.cos(w * t)))
        j = k - lead
        if j >= 0:
            t = j * 1e-3
            x_ref, v_ref = 7.5e-3 * math.sin(w * t), 7.5e-3 * w * math.cos(w * t)
            live.on_state(state(j, x_ref, v_ref, 5e-6 if j % 2 else -5e-6))
        held = max(held, len(live._stamps), len(live._truth_stamps))
    live.end_run()
    run = out[-1]
    assert [m["kind"] for m in out] == ["window"] * 29 + ["run"]
    assert run["ground_truth"] is True
    e = 3e-6 * np.sin(7 * np.arange(2000, 30_000) * 1e-3)
    assert run["error_band_m"] == pytest.approx([e.min(), e.max()], abs=1e-12)
    assert run["error_rms_m"] == pytest.approx(np.sqrt(np.mean(e * e)), rel=1e-9)
    assert run["error_n_samples"] == 28_000 and run["t_s"] == pytest.approx([0.0, 29.999])
    assert held < 1_200  # a window (1000 rows) and the truth ahead, not 30 000
