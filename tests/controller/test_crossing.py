"""The centre-crossing governor (controller/laws/crossing.py): the law's reference rests past the
centre while the preload flips, restarts smoothly and catches up; closed loop, the spool crosses
the preloaded centre without a slip."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from valvebench.controller.compare import Scenario, run_one, run_tables
from valvebench.controller.laws import crossing
from valvebench.controller.laws.common import Meas
from valvebench.controller.laws.friction import PAPER
from valvebench.controller.tuning import (TuningError, at_command_latency, at_loop_rate,
                                         load_tuning)

T, LEAD = 1e-3, 1.5e-3
P = crossing.CrossingParams()
V = -2.356e-3  # the paper sine's speed at its zero crossing (m/s)


def drive(x0: float = 30e-6, steps: int = 200, v: float = V, spool: float = 0.0,
          p: crossing.CrossingParams = P, spool_from: tuple[float, float] | None = None):
    """Govern a straight reference x_d = x0 + v·t through zero, the spool estimate held at
    ``spool`` (from time ``spool_from[0]`` on at ``spool_from[1]``); per step (t, x_d, x_g,
    v_g, preload factor, state, push (N))."""
    st, out = crossing.CrossingState(), []
    for k in range(steps):
        t = k * T
        x = x0 + v * t
        at = spool if spool_from is None or t < spool_from[0] else spool_from[1]
        m = Meas(at, at, 0.0, x, v, 0.0, x + v * LEAD, v, 0.0)
        g, st = crossing.govern(t, T, LEAD, m, st, p, PAPER)
        pre, _ = crossing.preload(t, T, st, p, (math.copysign(1.0, x + v * 2 * T), 0.0))
        out.append((t, x, g.x_d, g.v_d, pre, st, crossing.press(t, T, st, p)))
    return out


def test_reference_rests_past_the_centre_then_restarts_and_catches_up() -> None:
    run = drive()
    rest = [r for r in run if r[3] == 0.0]
    assert rest, "the governed reference never rested"
    t_flip = rest[0][5].t_flip
    # 2 µm past x = 0 (moving −) until the flip, then at the centre
    assert all(r[2] == pytest.approx(-P.past_m) for r in rest if r[0] < t_flip)
    assert all(r[2] == 0.0 for r in rest if r[0] >= t_flip)
    assert rest[-1][0] - rest[0][0] == pytest.approx(P.flip_s + P.dwell_s, abs=T)
    far = [r for r in run if r[1] > 20e-6]  # before the crossing: no change
    assert all(r[2] == r[1] and r[3] == V for r in far)
    xg = np.array([r[2] for r in run])
    back = np.diff(xg)[np.diff(xg) > 1e-12]  # backwards: only the return to the centre
    assert back == pytest.approx([P.past_m])
    assert np.max(np.abs(np.diff(xg))) <= abs(V) * T * (1 + 0.1) + 1e-12  # no jump
    vg = np.array([r[3] for r in run])
    after = [r for r in run if r[0] > rest[-1][0]]
    assert np.max(np.abs(np.diff([r[3] for r in after]))) < 0.25 * abs(V)  # smooth restart
    assert np.max(np.abs(vg)) <= abs(V) * (1 + (P.flip_s + P.dwell_s + P.restart_s) / P.catch_up_s)
    lag_m = np.array([r[2] - r[1] for r in run])  # x_g − x_d > 0: behind a reference moving −
    assert lag_m.min() > -1e-12
    # rest + half the restart, times the speed: what the catch-up then takes back
    assert lag_m.max() == pytest.approx(abs(V) * (P.flip_s + P.dwell_s + P.restart_s / 2),
                                        rel=0.15)
    assert lag_m[-1] < 0.25 * lag_m.max()  # decaying: 0.2 s is ~1.8 catch-up time constants


def test_an_advanced_reference_reaches_its_rest_early_and_leaves_less_lag() -> None:
    """``advance_s``: over ``advance_over_s`` before the rest the governed reference gains 4 ms
    on the profile, smoothly and at most 1.875·A/H faster (the quintic's peak slope); it rests as
    long as without it, and leaves with 4 ms less lag to catch up."""
    p = P._replace(advance_s=4e-3)
    plain, early = drive(x0=500e-6, steps=500), drive(x0=500e-6, steps=500, p=p)
    rest = [[r[0] for r in run if r[3] == 0.0] for run in (plain, early)]
    assert rest[1][0] == pytest.approx(rest[0][0] - p.advance_s, abs=T)
    assert rest[1][-1] - rest[1][0] == pytest.approx(rest[0][-1] - rest[0][0], abs=T)
    t_adv = next(r[5].t_advance for r in early if not math.isnan(r[5].t_advance))
    before = [r for r in early if r[0] < t_adv]
    assert before and all(r[2] == r[1] and r[3] == V for r in before)  # untouched until then
    lead = [r for r in early if t_adv + p.advance_over_s <= r[0] < rest[1][0]]
    assert lead and all(r[2] - r[1] == pytest.approx(V * p.advance_s, rel=1e-6) for r in lead)
    vg = np.array([r[3] for r in early if r[0] < rest[1][0]])
    assert np.max(np.abs(vg)) <= abs(V) * (1 + 1.875 * p.advance_s / p.advance_over_s) * 1.001
    assert np.max(np.abs(np.diff(vg))) < 0.01 * abs(V)  # no jump in speed
    xg = np.array([r[2] for r in early])
    assert np.max(np.abs(np.diff(xg))) <= abs(V) * T * 1.1 + 1e-12
    lag_m = [np.array([r[2] - r[1] for r in run]) for run in (plain, early)]
    assert lag_m[1].max() == pytest.approx(lag_m[0].max() - abs(V) * p.advance_s, rel=0.1)


def test_an_advance_is_undone_when_the_reference_turns_back_before_the_centre() -> None:
    """A reference that decelerates and turns back 20 µm short of the centre: the advance
    begun on its approach decays again (``catch_up_s``), and no crossing is planned."""
    p, st, gap = P._replace(advance_s=4e-3), crossing.CrossingState(), []
    a = V * V / (2 * 480e-6)  # from 500 µm at V to rest at 20 µm
    advanced = False
    for k in range(1200):
        t = k * T
        x, v = 500e-6 + V * t + 0.5 * a * t * t, V + a * t
        xa, va = x + v * LEAD + 0.5 * a * LEAD**2, v + a * LEAD
        g, st = crossing.govern(t, T, LEAD, Meas(x, x, v, x, v, a, xa, va, a), st, p, PAPER)
        advanced |= not math.isnan(st.t_advance)
        assert math.isnan(st.t_stop)
        gap.append(g.x_d - x)
    assert advanced and math.isnan(st.t_advance)
    assert max(abs(e) for e in gap) > 0.5 * abs(V) * p.advance_s * 0.5  # it had begun
    assert abs(gap[-1]) < 0.01 * abs(V) * p.advance_s  # and is gone
    assert np.max(np.abs(np.diff(gap))) < 0.1 * abs(V) * T  # smoothly


def test_the_preload_flips_inside_the_rest_never_before() -> None:
    run = drive()
    rest_start = next(r[5].t_stop for r in run if r[3] == 0.0)  # between two samples
    flipped = [r for r in run if r[4] != 1.0]
    assert flipped
    # a command at t acts over [t + T, t + 2T]: it carries the new sign only for periods that
    # start after the rest began plus flip_s
    assert flipped[0][0] + 2 * T > rest_start + P.flip_s
    restart = rest_start + P.flip_s + P.dwell_s
    assert flipped[0][0] + T < restart - P.dwell_s / 2  # and acts well before the restart
    assert all(r[4] == -1.0 for r in run if r[0] > restart)


def test_the_flip_waits_for_a_lagging_spool() -> None:
    """A spool estimate 3 µm short of the centre: no flip (the spring would launch it) until
    ``wait_s`` into the rest; the reference rests meanwhile."""
    run = drive(spool=3e-6)  # moving −, so +3 µm is short of the centre
    rest_start = next(r[5].t_stop for r in run if r[3] == 0.0)
    flipped = [r for r in run if r[4] != 1.0]
    assert flipped[0][0] + 2 * T > rest_start + P.wait_s
    assert all(r[3] == 0.0 for r in run if rest_start + T < r[0] < rest_start + P.wait_s)


def test_a_spool_short_of_the_centre_is_pressed_until_it_arrives() -> None:
    """``press_n_s``: 3 µm short, the push toward the centre grows from ``flip_s`` into the rest;
    once the spool is at the centre it ends, and the flip comes a period later than it would
    unpressed (the actuator lag lets the push decay before the preload steps)."""
    p = P._replace(press_n_s=1000.0)
    run = drive(spool=3e-6, p=p)  # never arrives: pressed until wait_s, then flipped
    rest_start = next(r[5].t_stop for r in run if r[3] == 0.0)
    pushed = [(r[0], r[6]) for r in run if r[6] != 0.0]
    assert all(push < 0.0 for _, push in pushed)  # toward the centre, the crossing moving −
    assert pushed[0][0] + 2 * T > rest_start + p.flip_s
    assert np.all(np.diff([push for _, push in pushed]) == pytest.approx(-p.press_n_s * T))
    assert pushed[-1][0] + 2 * T >= rest_start + p.wait_s - T
    arrive = rest_start + 6e-3
    run = drive(spool=3e-6, p=p, spool_from=(arrive, 0.0))
    decided = next(r[0] for r in run if math.isfinite(r[5].t_flip))
    assert arrive <= decided < arrive + T
    assert all(r[6] == 0.0 for r in run if r[0] >= decided)
    assert run[0][5].t_flip == math.inf and next(
        r[5].t_flip for r in run if r[0] == decided) == pytest.approx(decided + 2 * T)


def test_a_spool_has_arrived_once_its_estimate_has_stayed_at_the_centre() -> None:
    """``settle_s``: an estimate at the centre from 5 ms into the rest on decides the flip
    ``settle_s`` later, not at once."""
    p = P._replace(settle_s=2e-3)
    rest_start = next(r[5].t_stop for r in drive() if r[3] == 0.0)
    arrive = rest_start + 5e-3
    run = drive(spool=3e-6, p=p, spool_from=(arrive, 0.0))
    decided = next(r[0] for r in run if math.isfinite(r[5].t_flip))
    assert arrive + p.settle_s <= decided + 1e-12 < arrive + p.settle_s + T


def test_slow_crossings_and_references_at_rest_are_not_governed() -> None:
    for v in (0.0, 0.1e-3):
        run = drive(x0=3e-6, v=v)
        assert all(r[2] == r[1] for r in run) and all(math.isnan(r[5].t_stop) for r in run)


def test_a_crossing_table_that_waits_less_than_its_earliest_flip_is_refused(tmp_path) -> None:
    f = tmp_path / "t.toml"
    f.write_text('base = "stiff"\n[adaptive.crossing]\nflip_s = 5e-3\nwait_s = 4e-3\n')
    with pytest.raises(TuningError, match=r"'adaptive.crossing.wait_s'.*'adaptive.crossing.flip_s'"):
        load_tuning(str(f))
    f.write_text('base = "stiff"\n[feedforward.crossing]\npast_m = -1e-6\n')
    with pytest.raises(TuningError, match=r"key 'feedforward.crossing.past_m' = -1e-06 outside"):
        load_tuning(str(f))
    f.write_text('base = "stiff"\n[adaptive.crossing]\ndwel_s = 4e-3\n')
    with pytest.raises(TuningError, match="adaptive.crossing.dwel_s"):
        load_tuning(str(f))


def test_the_smooth_tuning_governs_both_model_based_laws() -> None:
    smooth = load_tuning("smooth")
    assert smooth.adaptive.crossing is not None and smooth.feedforward.crossing is not None
    assert load_tuning("stiff").adaptive.crossing is None  # the stiff law keeps the paper's rule


def test_the_figure_script_s_tuning_without_the_plan_is_the_smooth_one_less_its_plan(
        tmp_path) -> None:
    """bench/crossing_trace.py draws docs' crossing figure against the smooth tuning with its
    crossing tables cut out, written elsewhere: it loads (its friction file found in the
    package), has no plan, and keeps the rest of the smooth tuning."""
    spec = importlib.util.spec_from_file_location(
        "crossing_trace", Path(__file__).parents[2] / "bench" / "crossing_trace.py")
    assert spec is not None and spec.loader is not None
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    cut, smooth = load_tuning(script.without_plan(tmp_path)), load_tuning("smooth")
    assert cut.adaptive.crossing is None and cut.feedforward.crossing is None
    assert cut.adaptive._replace(crossing=smooth.adaptive.crossing) == smooth.adaptive
    assert cut.estimator == smooth.estimator


def crossing_error(law: str, seed: int, scenario: Scenario) -> tuple[float, float, float]:
    """(max |e| (m) within 0.3 s after each zero crossing of the reference past the settling
    window, reverse-motion share, max |v| (m/s) there) on the bench's truth."""
    t = run_tables(scenario, law, seed)
    st = t.state.set_index("stamp_ns")
    truth = t.truth.set_index("stamp_ns").reindex(st.index)
    time_s = (st.index.to_numpy() - st.index[0]) * 1e-9
    xr, x = st["x_ref_m"].to_numpy(), truth["position_m"].to_numpy()
    v, vr = truth["velocity_m_s"].to_numpy(), st["v_ref_m_s"].to_numpy()
    zc = np.where((np.diff(np.sign(xr)) != 0) & (time_s[1:] > 2.0))[0]
    assert len(zc) >= 1, "no zero crossing after the settling window"
    near = np.zeros(len(xr), bool)
    for k in zc:
        near[k:k + 300] = True
    sliding = near & (np.abs(vr) > 1e-3)
    reverse = float(np.mean(v[sliding] * vr[sliding] < 0.0))
    return float(np.abs(x - xr)[near].max()), reverse, float(np.abs(v[near]).max())


@pytest.mark.timeout(300)
@pytest.mark.parametrize("law", ["adaptive", "feedforward"])
def test_the_spool_crosses_the_preloaded_centre_without_a_slip(law: str) -> None:
    """The nominal bench (F_mk0 = 50 N), seeds 0, 1, 3 (their random phases put a crossing
    after the settling window within 8 s): every crossing after the settling
    window within 20 µm of the test profile's reference (adaptive 8.0, 11.2, 9.9 µm,
    feed-forward 11.2, 16.4, 13.1; 14.1-18.1 and 19.4-24.7 before the plan's advance), no
    reverse motion, and the spool never faster than 1.5× the reference (a slip runs to
    ~60 mm/s; docs/controller-tuning.md 14 and 23)."""
    for seed in (0, 1, 3):
        e, reverse, v = crossing_error(law, seed, Scenario(duration_s=8.0, tuning="smooth"))
        assert e <= 20e-6, (law, seed, e)
        assert reverse <= 0.01, (law, seed, reverse)
        assert v <= 1.5 * 2.356e-3, (law, seed, v)


def test_at_another_loop_rate_the_plan_counts_the_same_periods() -> None:
    """controller.tuning.at_loop_rate: the rest's command-counted times (flip, settle, dwell)
    scale with the period, the spool's (wait, restart, catch-up) and the press rate do not;
    at the tuning's own rate nothing changes."""
    smooth = load_tuning("smooth")
    assert at_loop_rate(smooth, 1000.0) == smooth
    for law in ("adaptive", "feedforward"):
        p, fast = getattr(smooth, law).crossing, getattr(at_loop_rate(smooth, 2000.0), law).crossing
        assert (fast.flip_s, fast.settle_s, fast.dwell_s) == (p.flip_s / 2, p.settle_s / 2,
                                                              p.dwell_s / 2)
        assert fast._replace(flip_s=p.flip_s, settle_s=p.settle_s, dwell_s=p.dwell_s) == p
    assert at_loop_rate(load_tuning("stiff"), 2000.0).adaptive.crossing is None


def test_at_a_shorter_command_latency_the_lead_and_the_ekf_follow() -> None:
    """controller.tuning.at_command_latency: the reference lead stays the middle of the period
    the command acts over (0.3 ms + T/2), the crossing's rests for a command in flight (flip,
    dwell) are 0.7 ms shorter, the EKF is told when a command takes over; at 0 (the next cycle
    boundary) or one period nothing changes."""
    smooth = load_tuning("smooth")
    assert at_command_latency(smooth, 0.0) is smooth
    assert at_command_latency(smooth, smooth.period_s) is smooth
    soon = at_command_latency(smooth, 0.3e-3)
    for lead in (soon.lead_s, soon.adaptive.lead_s, soon.feedforward.lead_s):
        assert lead == pytest.approx(0.3e-3 + smooth.period_s / 2, abs=1e-15)
    assert soon.estimator == smooth.estimator._replace(command_delay_s=0.3e-3)
    for law in ("adaptive", "feedforward"):
        p, q = getattr(smooth, law), getattr(soon, law)
        assert (q.crossing.flip_s, q.crossing.dwell_s) == pytest.approx(
            (p.crossing.flip_s - 0.7e-3, p.crossing.dwell_s - 0.7e-3), abs=1e-15)
        assert q._replace(lead_s=p.lead_s, crossing=q.crossing._replace(
            flip_s=p.crossing.flip_s, dwell_s=p.crossing.dwell_s)) == p


@pytest.mark.timeout(300)
def test_an_amplifier_applying_on_arrival_keeps_the_crossing_smooth() -> None:
    """The bench applies each command 0.3 ms after its sample (``command_latency_s``), the
    adaptive law told so: the crossings of seeds 0, 1, 3 as in the test above, within 15 µm
    (8.1, 10.5, 9.9 µm; 8.0, 11.2, 9.9 at the default one-period delay)."""
    for seed in (0, 1, 3):
        sc = Scenario(duration_s=8.0, tuning="smooth", command_latency_s=0.3e-3)
        e, reverse, v = crossing_error("adaptive", seed, sc)
        assert e <= 15e-6, (seed, e)
        assert reverse <= 0.01, (seed, reverse)
        assert v <= 1.5 * 2.356e-3, (seed, v)


@pytest.mark.timeout(300)
def test_at_2_khz_the_shorter_rest_keeps_the_crossing_within_8_um() -> None:
    """The smooth adaptive law at 2 kHz, seeds 0 and 3, 8 s: every crossing after the settling
    window within 8 µm (4.8 and 5.7 µm; 10.1 and 11.4 before the plan's advance, 13.5 and 15.1
    with the 1 kHz rest's 2 ms), reverse motion at most 1 % (docs/controller-tuning.md
    sections 18 and 23)."""
    for seed in (0, 3):
        sc = Scenario(duration_s=8.0, tuning="smooth", loop_rate_hz=2000.0)
        e, reverse, _ = crossing_error("adaptive", seed, sc)
        assert e <= 8e-6, (seed, e)
        assert reverse <= 0.01, (seed, reverse)


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_the_crossing_converges_in_the_plant_step() -> None:
    """The same crossing at 10 kHz (the file's) and 100 kHz of plant integration: max |e| and
    the dead-zone lag agree within 2 µm and 1 ms (seed 1, 12 s)."""
    runs = [run_one(Scenario(duration_s=12.0, tuning="smooth", laws=("adaptive",),
                             rate_hz=rate), "adaptive", 1) for rate in (1e4, 1e5)]
    assert runs[0]["error_max_abs_m"] == pytest.approx(runs[1]["error_max_abs_m"], abs=2e-6)
    lag = [np.nanmax(np.abs(r["dead_zone_lag_s"])) for r in runs]
    assert lag[0] == pytest.approx(lag[1], abs=1e-3)
