"""Metrics on synthetic signals with known answers (SI: m, m/s, s)."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis.metrics import (
    EmptyWindowError, MetricsError, MisalignedInputError, NonFiniteInputError, dead_zone_lag,
    error_band, estimate_velocity, event_counts, reversal_dwell, sample_gaps, summarise,
    summarise_health,
)
from daq.wire.messages import EventKind

FS = 1000.0  # Hz


def series(t: np.ndarray, x: np.ndarray) -> pd.Series:
    return pd.Series(x, index=pd.Index(t, dtype=np.float64))


def time(duration_s: float, fs: float = FS) -> np.ndarray:
    return np.arange(int(round(duration_s * fs)) + 1) / fs


def triangle(t: np.ndarray, amplitude: float, period: float) -> np.ndarray:
    """Triangle wave from −amplitude (t = 0) to +amplitude (t = period/2); apexes on k·P/2."""
    phase = np.mod(t / period, 1.0)
    return amplitude * (4.0 * np.abs(phase - 0.5) - 1.0) * -1.0


# --- error band ----------------------------------------------------------------------------

OFFSET = 5e-6


def offset_sine() -> tuple[pd.Series, pd.Series, np.ndarray]:
    t = time(20.0)
    ref = 7.5e-3 * np.sin(0.1 * np.pi * t)
    pos = ref + OFFSET
    pos[t < 2.0] += 1e-3  # transient, excluded by default
    pos[10_000] += 40e-6  # spikes at t = 10 s and 15 s
    pos[15_000] -= 30e-6
    return series(t, pos), series(t, ref), t


def test_error_band_known_offset_and_spikes() -> None:
    pos, ref, t = offset_sine()
    b = error_band(pos, ref)
    n = np.count_nonzero(t >= 2.0)
    assert b.n_samples == n
    assert b.window == (2.0, 20.0)
    assert b.band[0] == pytest.approx(OFFSET - 30e-6, abs=1e-12)
    assert b.band[1] == pytest.approx(OFFSET + 40e-6, abs=1e-12)
    assert b.max_abs == pytest.approx(OFFSET + 40e-6, abs=1e-12)
    assert b.p1 == pytest.approx(OFFSET, abs=1e-12)
    assert b.p99 == pytest.approx(OFFSET, abs=1e-12)
    rms = math.sqrt(((n - 2) * OFFSET**2 + (OFFSET + 40e-6) ** 2 + (OFFSET - 30e-6) ** 2) / n)
    assert b.rms == pytest.approx(rms, rel=1e-9)
    assert b.mean == pytest.approx(OFFSET + 10e-6 / n, rel=1e-9)


def test_error_band_explicit_window_and_settle() -> None:
    pos, ref, _ = offset_sine()
    b = error_band(pos, ref, window_s=(11.0, 14.0))
    assert b.band == pytest.approx((OFFSET, OFFSET), abs=1e-12)
    assert b.n_samples == 3001 and b.window == (11.0, 14.0)
    assert error_band(pos, ref, settle_s=0.0).band[1] == pytest.approx(1e-3 + OFFSET)


def test_error_band_empty_window() -> None:
    pos, ref, _ = offset_sine()
    with pytest.raises(EmptyWindowError, match="no samples"):
        error_band(pos, ref, settle_s=30.0)
    with pytest.raises(ValueError):  # the tree inherits ValueError
        error_band(pos, ref, window_s=(12.0, 11.0))


def test_error_band_nan_reports_count_and_place() -> None:
    pos, ref, _ = offset_sine()
    x = pos.to_numpy().copy()
    x[[5000, 5001, 7000]] = np.nan
    x[100] = np.nan  # inside the excluded transient: ignored
    with pytest.raises(NonFiniteInputError, match=r"x_m: 3 non-finite.*t=5\.000000 s.*t=7\.0"):
        error_band(series(pos.index.to_numpy(), x), ref)
    assert error_band(series(pos.index.to_numpy(), x), ref, window_s=(8, 9)).n_samples == 1001


def test_error_band_misaligned_inputs() -> None:
    pos, ref, _ = offset_sine()
    with pytest.raises(MisalignedInputError):
        error_band(pos.iloc[:-1], ref)
    shifted = series(ref.index.to_numpy() + 1e-4, ref.to_numpy())
    with pytest.raises(MisalignedInputError):
        error_band(pos, shifted)
    with pytest.raises(MisalignedInputError, match="strictly increasing"):
        error_band(pos.iloc[::-1], ref.iloc[::-1])
    clock = pd.date_range("2026-12-13", periods=len(pos), freq="ms")
    with pytest.raises(MisalignedInputError, match="numeric time"):
        error_band(pd.Series(pos.to_numpy(), index=clock), pd.Series(ref.to_numpy(), index=clock))
    with pytest.raises(MetricsError, match="Series"):
        error_band(pos.to_numpy(), ref)  # type: ignore[arg-type]


# --- dead-zone lag -------------------------------------------------------------------------

D = 50e-6  # dead band half-width, m
LAG = 0.123
FS_ODD = 997.0  # lag and crossings fall between samples


def ramp_case(direction: int, lag: float = LAG, fs: float = FS_ODD):
    t = time(10.0, fs)
    ref = direction * 1e-3 * (t - 5.0)
    pos = direction * 1e-3 * (t - lag - 5.0)
    return series(t, ref), series(t, pos)


@pytest.mark.parametrize("direction", [1, -1])
def test_dead_zone_lag_ramp_both_directions(direction: int) -> None:
    ref, pos = ramp_case(direction)
    r = dead_zone_lag(ref, pos, dead_band_m=D)
    assert len(r.passages) == 1
    p = r.passages[0]
    assert p.direction == direction and p.completed
    assert p.t_ref_exit_s == pytest.approx(5.05, abs=1e-9)
    assert p.lag_s == pytest.approx(LAG, abs=1e-6)
    assert r.max_lag_s == p.lag_s and r.n_incomplete == 0


@settings(max_examples=25, deadline=None)
@given(lag=st.floats(0.0005, 0.4), fs=st.floats(200.0, 5000.0))
def test_dead_zone_lag_is_sub_sample_accurate(lag: float, fs: float) -> None:
    ref, pos = ramp_case(1, lag, fs)
    assert dead_zone_lag(ref, pos, dead_band_m=D).max_lag_s == pytest.approx(lag, abs=1e-6)


def test_dead_zone_lag_triangle_many_passages() -> None:
    t = time(10.0, FS_ODD)
    ref = triangle(t, 1e-3, 2.0)
    pos = triangle(t - LAG, 1e-3, 2.0)
    r = dead_zone_lag(series(t, ref), series(t, pos), dead_band_m=D)
    # zero crossings at 0.5, 1.5, …, 9.5 s
    assert [p.direction for p in r.passages] == [1, -1] * 5
    assert all(p.lag_s == pytest.approx(LAG, abs=1e-6) for p in r.passages)
    assert r.passages[1].t_ref_exit_s == pytest.approx(1.5 + 0.025, abs=1e-9)


def test_dead_zone_lag_passage_never_completes() -> None:
    t = time(10.0, FS_ODD)
    ref = triangle(t, 1e-3, 2.0)
    pos = triangle(t - LAG, 1e-3, 2.0)
    pos[t > 5.8] = 0.0  # stuck in the band from before the passage at 6.5 s to the end
    r = dead_zone_lag(series(t, ref), series(t, pos), dead_band_m=D)
    done = [p for p in r.passages if p.completed]
    assert len(done) == 6 and r.n_incomplete == 4
    assert math.isnan(r.passages[6].lag_s) and math.isnan(r.passages[6].t_pos_exit_s)
    assert r.max_lag_s == pytest.approx(LAG, abs=1e-6)


def test_dead_zone_lag_late_past_next_passage_is_incomplete() -> None:
    t = time(4.0, FS_ODD)
    ref = triangle(t, 1e-3, 2.0)  # passages at 0.5 s (+) and 1.5 s (−)
    pos = triangle(t - 1.2, 1e-3, 2.0)  # lags more than the half period
    pos[t < 1.2] = -1e-3
    r = dead_zone_lag(series(t, ref), series(t, pos), dead_band_m=D)
    assert not r.passages[0].completed


def test_dead_zone_lag_excursion_into_band_is_no_passage() -> None:
    t = time(6.0)
    # from +1 mm into the band (down to 0) and back, then through the band to −1 mm
    ref = np.interp(t, [0, 1, 2, 3, 5, 6], [1e-3, 0.0, 1e-3, 1e-3, -1e-3, -1e-3])
    pos = ref.copy()
    r = dead_zone_lag(series(t, ref), series(t, pos), dead_band_m=D)
    assert len(r.passages) == 1
    p = r.passages[0]
    assert p.direction == -1 and p.lag_s == pytest.approx(0.0, abs=1e-9)
    assert p.t_ref_exit_s == pytest.approx(4.05, abs=1e-9)


def test_dead_zone_lag_position_leads_is_negative() -> None:
    ref, pos = ramp_case(1, lag=-0.04)
    assert dead_zone_lag(ref, pos, dead_band_m=D).max_lag_s == pytest.approx(-0.04, abs=1e-6)


def test_dead_zone_lag_rejects_nan_and_bad_band() -> None:
    ref, pos = ramp_case(1)
    x = pos.to_numpy().copy()
    x[10] = np.nan
    with pytest.raises(NonFiniteInputError, match="x_m: 1 non-finite"):
        dead_zone_lag(ref, series(ref.index.to_numpy(), x), dead_band_m=D)
    with pytest.raises(MetricsError):
        dead_zone_lag(ref, pos, dead_band_m=-1.0)


# --- reversal dwell ------------------------------------------------------------------------

A_TRI, P_TRI, SPEED = 1e-3, 2.0, 2e-3  # triangle: 1 mm amplitude, 2 s period, 2 mm/s
HOLDS = [0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40]  # at the reversals 1, 2, …, 7 s
RAMP = 0.004  # half-width of the velocity transitions, s


def held_velocity(t: np.ndarray) -> np.ndarray:
    """Velocity of a spool that follows the triangle but sits still HOLDS[k] after reversal k."""
    knots, values = [0.0], [SPEED]
    for k, hold in enumerate(HOLDS):
        t_r, new = 1.0 + k, (-1.0) ** (k + 1) * SPEED
        knots += [t_r - RAMP, t_r + RAMP, t_r + hold - RAMP, t_r + hold + RAMP]
        values += [-new, 0.0, 0.0, new]
    return np.interp(t, knots, values)


def triangle_case(fs: float = FS):
    t = time(7.9, fs)
    return t, series(t, triangle(t, A_TRI, P_TRI)), held_velocity(t)


def test_reversal_dwell_known_holds_with_v_hat() -> None:
    t, ref, v = triangle_case()
    r = reversal_dwell(ref, threshold_m_s=SPEED / 2, v_hat=series(t, v))
    assert [x.t_reversal_s for x in r.reversals] == pytest.approx(range(1, 8), abs=1e-9)
    assert [x.direction for x in r.reversals] == [-1, 1] * 3 + [-1]
    # the differenced triangle reaches the threshold half a sample after the corner
    assert [x.dwell_s for x in r.reversals] == pytest.approx(HOLDS, abs=0.5 / FS + 1e-9)
    assert r.max_dwell_s == pytest.approx(0.40, abs=0.5 / FS + 1e-9)


def test_reversal_dwell_from_differentiated_position() -> None:
    t, ref, v = triangle_case()
    pos = np.concatenate([[0.0], np.cumsum((v[1:] + v[:-1]) / 2 * np.diff(t))]) - A_TRI
    r = reversal_dwell(ref, threshold_m_s=SPEED / 2, x_m=series(t, pos))
    assert [x.dwell_s for x in r.reversals] == pytest.approx(HOLDS, abs=0.5 / FS + 1e-5)


def test_reversal_dwell_of_perfect_follower_on_sine() -> None:
    amp, w, thr = 7.5e-3, 0.1 * np.pi, 0.5e-3
    t = time(40.0) + 0.0003  # reversals fall between samples
    ref = series(t, amp * np.sin(w * t))
    v = series(t, amp * w * np.cos(w * t))
    r = reversal_dwell(ref, threshold_m_s=thr, v_hat=v, v_ref=v)
    expected = math.asin(thr / (amp * w)) / w  # time to reach thr after the reversal
    assert [x.t_reversal_s for x in r.reversals] == pytest.approx([5, 15, 25, 35], abs=1e-6)
    assert [x.t_ref_move_s for x in r.reversals] == pytest.approx(
        [5 + expected, 15 + expected, 25 + expected, 35 + expected], abs=1e-6)
    assert [x.dwell_s for x in r.reversals] == [0.0] * 4  # it does what the reference does
    assert r.reversals[0].t_stop_s == pytest.approx(5 - expected, abs=1e-6)


def test_reversal_dwell_counts_only_the_time_beyond_the_reference() -> None:
    amp, w, thr, lag = 7.5e-3, 0.1 * np.pi, 0.5e-3, 0.25
    t = time(40.0) + 0.0003
    ref = series(t, amp * np.sin(w * t))
    v_ref = amp * w * np.cos(w * t)
    v = v_ref.copy()
    for t_r in (5.0, 15.0, 25.0, 35.0):  # the spool sticks for 0.25 s beyond the reference
        t_mv = t_r + math.asin(thr / (amp * w)) / w
        v[(t > t_r) & (t < t_mv + lag)] = 0.0
    r = reversal_dwell(ref, threshold_m_s=thr, v_hat=series(t, v), v_ref=series(t, v_ref))
    assert [x.dwell_s for x in r.reversals] == pytest.approx([lag] * 4, abs=2e-3)


def test_reversal_dwell_never_moves_again() -> None:
    t, ref, v = triangle_case()
    v[t > 6.5] = 0.0  # stuck from before the last reversal to the end
    r = reversal_dwell(ref, threshold_m_s=SPEED / 2, v_hat=series(t, v))
    assert r.n_incomplete == 1 and not r.reversals[-1].completed
    assert math.isnan(r.reversals[-1].dwell_s)
    assert r.max_dwell_s == pytest.approx(0.35, abs=0.5 / FS + 1e-9)


def test_reversal_dwell_leading_spool_has_zero_dwell() -> None:
    t, ref, _ = triangle_case()
    v = series(t, np.gradient(triangle(t + 0.05, A_TRI, P_TRI), t))  # reverses 50 ms early
    r = reversal_dwell(ref, threshold_m_s=SPEED / 2, v_hat=v)
    assert len(r.reversals) == 7 and all(x.dwell_s == 0.0 for x in r.reversals)


def test_reversal_detection_merges_chatter() -> None:
    t = time(4.0)
    v = np.where(t < 1.0, 1e-3, -1e-3)
    v[(t > 1.002) & (t < 1.004)] = 1e-3  # +,−,+,− within 4 ms: one reversal at 0.9995 s
    v[(t > 2.0) & (t < 2.002)] = 1e-3  # −,+,− within 2 ms: no reversal
    v[t > 3.0] = 1e-3
    v[(t > 3.001) & (t < 3.003)] = -1e-3  # −,+,−,+ within 3 ms: one reversal at 3.0005 s
    ref = series(t, np.zeros_like(t))
    r = reversal_dwell(ref, threshold_m_s=1e-4, v_ref=series(t, v), v_hat=series(t, v))
    assert [x.direction for x in r.reversals] == [-1, 1]
    assert [x.t_reversal_s for x in r.reversals] == pytest.approx([0.9995, 3.0005], abs=1e-9)


def test_reversal_dwell_argument_errors() -> None:
    t, ref, v = triangle_case()
    with pytest.raises(MetricsError, match="v_hat or x_m"):
        reversal_dwell(ref, threshold_m_s=1e-3)
    with pytest.raises(MetricsError, match="threshold"):
        reversal_dwell(ref, threshold_m_s=0.0, v_hat=series(t, v))
    with pytest.raises(MisalignedInputError):
        reversal_dwell(ref, threshold_m_s=1e-3, v_hat=series(t[:-1], v[:-1]))


def test_estimate_velocity_of_ramp_and_sine() -> None:
    t = time(10.0)
    v = estimate_velocity(series(t, 2e-3 * t + 1e-3))
    assert np.allclose(v.to_numpy(), 2e-3, atol=1e-12) and v.index.equals(pd.Index(t))
    w = 2 * np.pi
    v = estimate_velocity(series(t, 1e-3 * np.sin(w * t)), smoothing_s=0.01).to_numpy()
    assert np.max(np.abs(v[10:-10] - 1e-3 * w * np.cos(w * t[10:-10]))) < 1e-3 * w * 2e-3


# --- run health ----------------------------------------------------------------------------


def sample_table(seq: list[int], period_ns: int = 1_000_000) -> pd.DataFrame:
    s = np.asarray(seq, dtype=np.uint64)
    return pd.DataFrame({"seq": s, "stamp_ns": s * np.uint64(period_ns) + np.uint64(7)})


def test_sample_gaps_from_seq_and_stamps() -> None:
    seq = [i for i in range(100) if i not in (10, 11, 12, 50)]
    g = sample_gaps(sample_table(seq))
    assert (g.n_samples, g.seq_missing, g.seq_gaps, g.seq_max_gap) == (96, 4, 2, 3)
    assert g.seq_disorder == 0
    assert g.period_s == pytest.approx(1e-3)
    assert g.time_gaps == 2 and g.time_max_interval_s == pytest.approx(4e-3)


def test_sample_gaps_disorder_duplicates_and_given_period() -> None:
    g = sample_gaps(sample_table([0, 1, 3, 2, 4, 4, 5]), period_s=1e-3)
    assert g.seq_missing == 0 and g.seq_disorder == 2
    assert g.time_gaps == 0
    g = sample_gaps(sample_table(list(range(10)), period_ns=2_000_000), period_s=1e-3)
    assert g.time_gaps == 9  # every 2 ms interval is > 1.5 × 1 ms


def test_sample_gaps_requires_columns() -> None:
    with pytest.raises(MetricsError, match="stamp_ns"):
        sample_gaps(pd.DataFrame({"seq": [1, 2]}))


def event_table(rows: list[tuple[int, int, int]]) -> pd.DataFrame:
    """Rows of (kind, code, count), one per ms."""
    return pd.DataFrame({"host_ns": np.arange(len(rows)) * 1_000_000,
                         "kind": [r[0] for r in rows], "code": [r[1] for r in rows],
                         "count": [r[2] for r in rows], "value": 0.0, "detail": ""})


def test_event_counts_by_kind_with_running_counts() -> None:
    k = EventKind
    rows = [(k.RUN_START, 0, 1), (k.DEADLINE_MISS, 0, 1), (k.DEADLINE_MISS, 0, 2),
            (k.WATCHDOG_TRIP, 0, 1), (k.DEADLINE_MISS, 0, 5),  # rate-limited: 3 and 4 unsent
            (k.BAD_FRAME, 1, 1), (k.BAD_FRAME, 3, 1), (k.SERVICE_START, 0, 1),
            (k.DEADLINE_MISS, 0, 2), (42, 0, 1)]  # restart: 2 more misses; an unknown kind
    c = event_counts(event_table(rows))
    assert c.occurrences["DEADLINE_MISS"] == 7 and c.rows["DEADLINE_MISS"] == 4
    assert c.occurrences["WATCHDOG_TRIP"] == 1 and c.occurrences["BAD_FRAME"] == 2
    assert c.occurrences["SAMPLE_GAP"] == 0 and c.occurrences["KIND_42"] == 1
    assert set(c.occurrences) >= {e.name for e in EventKind}


def test_event_counts_without_running_counts_uses_rows() -> None:
    rows = [(EventKind.SAMPLE_GAP, 0, 0)] * 3
    assert event_counts(event_table(rows)).occurrences["SAMPLE_GAP"] == 3
    assert event_counts(event_table([])).occurrences["WATCHDOG_TRIP"] == 0


# --- summaries -----------------------------------------------------------------------------


def test_summarise_is_flat_json_and_matches_the_metrics() -> None:
    t = time(10.0, FS_ODD)
    ref = series(t, triangle(t, 1e-3, 2.0))
    pos = series(t, triangle(t - LAG, 1e-3, 2.0) + OFFSET)
    s = summarise(ref, pos, dead_band_m=D, dwell_threshold_m_s=1e-3)
    back = json.loads(json.dumps(s, allow_nan=False))
    assert back == s
    for key in ("error_band_m", "error_rms_m", "error_max_abs_m", "error_p1_m", "error_p99_m",
                "dead_zone_lag_s", "reversal_dwell_s"):
        assert key in s
    assert s["error_band_m"] == list(error_band(pos, ref).band)
    assert len(s["dead_zone_lag_s"]) == 10
    shift = OFFSET / 2e-3  # the offset moves the exits by offset / slope (2 mm/s)
    assert s["dead_zone_lag_s"] == pytest.approx([LAG - shift, LAG + shift] * 5, abs=1e-6)
    assert s["dead_zone_lag_max_s"] == pytest.approx(LAG + shift, abs=1e-6)
    assert s["dead_zone_t_s"][0] == pytest.approx(0.525, abs=1e-9)
    # a delayed triangle never sits still: no flat top, only the smoothing's blur (< 20 ms)
    assert s["reversals"] == 9 and s["reversal_incomplete"] == 0
    assert all(0.0 < d < 0.02 for d in s["reversal_dwell_s"])


def test_summarise_without_passages_gives_none_max() -> None:
    t = time(5.0)
    ref = series(t, np.full_like(t, 1e-3))
    s = summarise(ref, ref, dead_band_m=D, dwell_threshold_m_s=1e-3)
    assert s["dead_zone_lag_max_s"] is None and s["dead_zone_lag_s"] == []
    assert s["reversal_dwell_max_s"] is None and s["error_band_m"] == [0.0, 0.0]
    json.dumps(s, allow_nan=False)


def test_summarise_health_keys() -> None:
    h = summarise_health(sample_table([0, 1, 2, 5]),
                         event_table([(EventKind.DEADLINE_MISS, 0, 3)]))
    assert h["seq_missing"] == 2 and h["samples_n_samples"] == 4 and h["time_gaps"] == 1
    assert h["deadline_misses"] == 1 and h["watchdog_trips"] == 0
    assert h["events_deadline_miss"] == 1
    json.dumps(h, allow_nan=False)
