"""Closed loop on the simulated bench, through the daq's own frame and command path
(controller.compare.run_tables): no divergence, the linearised loop's verdict on smoothness
holds on the nonlinear bench, and issue #14's targets (those missed today are strict xfails).

Short runs only; the long comparison is ``valvebench simulate`` / bench/controller_study.py.
"""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from valvebench.analysis.comparison import lags_after
from valvebench.controller.compare import Scenario, run_one, run_tables
from valvebench.controller.tuning import at_loop_rate, load_tuning

TUNING = load_tuning()  # the default: smooth
STIFF = load_tuning("stiff")
SCENARIOS = {
    "nominal": Scenario(duration_s=6.0),
    "drift": Scenario(duration_s=6.0, drift=(1.3, 2.0, 4.0), start_scale=0.7),
    "minus30": Scenario(duration_s=6.0, friction_scale=0.7),
    "plus30": Scenario(duration_s=6.0, friction_scale=1.3),
}
SEEDS = range(20)
#: seeds 0-2 in the quick suite, the rest with ``-m slow`` (README: the full suite)
SEED_GROUPS = [pytest.param(SEEDS[:3], id="seeds0-2"),
               pytest.param(SEEDS[3:], id="seeds3-19", marks=pytest.mark.slow)]


def extremes(job: tuple[str, str, int]) -> dict[str, float]:
    """The largest magnitudes of one run (worker of the divergence test)."""
    law, scenario, seed = job
    t = run_tables(SCENARIOS[scenario], law, seed)
    st = t.state
    e = t.truth.set_index("stamp_ns")["position_m"].reindex(st["stamp_ns"]).to_numpy() \
        - st["x_ref_m"].to_numpy()
    out = {"e": float(np.max(np.abs(e))), "i": float(t.command["current_a"].abs().max()),
           "finite": float(np.isfinite(st.select_dtypes("number").drop(
               columns=(["eps_m_s", "z0_hat_m", "z1_hat_m", "sigma0_hat_n_m", "sigma1_hat_n_s_m",
                         "sigma_hat_n_s_m"] if law != "adaptive" else [])
               + (["friction_hat_n"] if law == "pid" else [])).to_numpy()).all())}
    if law == "adaptive":
        for col, bounds in (("sigma0_hat_n_m", TUNING.adaptive.s0_bounds),
                            ("sigma1_hat_n_s_m", TUNING.adaptive.s1_bounds),
                            ("sigma_hat_n_s_m", TUNING.adaptive.s_bounds)):
            scale = 0.7 if scenario == "drift" else 1.0  # scaled_start scales the bounds too
            lo, hi = bounds[0] * scale, bounds[1] * scale
            out[col] = float(((st[col] >= lo - 1e-9) & (st[col] <= hi + 1e-9)).all())
    return out


CASES = [(law, scn) for law in ("pid", "adaptive") for scn in SCENARIOS] + \
    [("feedforward", scn) for scn in ("nominal", "drift", "plus30")]


@pytest.mark.timeout(600)
@pytest.mark.parametrize("seeds", SEED_GROUPS)
def test_no_divergence_over_20_seeds_and_four_benches(seeds: range):
    """Bounded command, error and estimates for every law, bench and seed (6 s: a reversal or
    a zero crossing in each, random phase), on the default tuning. Fixed feed-forward on the
    −30 % bench is left out: its friction is 43 % high there; on the stiff loops it
    over-compensated into a limit cycle at the end stops, on the default's it slips by up to
    0.7 mm (20 seeds × 40 s, docs/controller-tuning.md section 19)."""
    jobs = [(law, scn, seed) for law, scn in CASES for seed in seeds]
    with ProcessPoolExecutor(2) as pool:
        results = list(pool.map(extremes, jobs, chunksize=4))
    for (law, scn, seed), r in zip(jobs, results):
        where = f"{law} on {scn}, seed {seed}"
        assert r.pop("finite") == 1.0, where
        assert r.pop("i") <= 2.5 + 1e-9, where  # the actuator map's clamp
        assert r.pop("e") < 1e-3, where  # a slip may happen, a divergence may not
        assert all(v == 1.0 for v in r.values()), f"{where}: estimate outside its bounds {r}"


# Targets of issue #14. The stiff loops of the first studies (``--tuning stiff``) are linearly
# unstable about sliding at 1 kHz with ~2 ms of loop delay (bench/loop_linear.py: spectral radius
# 1.4-1.9) and sit in a ~140 Hz limit cycle; the default (smooth) loops are stable, slide without
# reversals and cross the preloaded centre without a slip (docs/controller-tuning.md sections
# 13-19). The PID has no friction model and stick-slips at any stable gain (section 11): its
# smoothness is a strict xfail, as is the drift target below. strict: when a change meets them,
# these fail and must be unmarked.


def target_missed(reason: str):
    """Strict xfail, in the slow tier (~90 s of simulation for targets known to be missed)."""
    return pytest.mark.xfail(strict=True, reason=f"#14: {reason}")


NO_FRICTION_MODEL = target_missed("no friction model: the PID stick-slips at any stable gain")


@pytest.mark.slow
@pytest.mark.parametrize("law", [pytest.param("pid", marks=NO_FRICTION_MODEL),
                                 "feedforward", "adaptive"])
def test_every_law_slides_smoothly(law: str):
    """The default tuning's laws, sliding (|v_ref| > 1 mm/s, outside the centre band), on the
    bench's true velocity (12 s, seed 3): at most 1 % of the samples against the reference,
    velocity error RMS at most 0.3 mm/s."""
    m = run_one(Scenario(duration_s=12.0), law, 3)
    assert m["reverse_motion_share"] <= 0.01
    assert m["sliding_velocity_error_rms_m_s"] <= 0.3e-3


@pytest.mark.parametrize("bench", ["nominal", "drift", "minus30", "plus30"])
def test_the_smooth_adaptive_law_slides_smoothly(bench: str):
    """``--tuning smooth`` (the spool's EKF) on the four benches (12 s, seed 3): at most 1 % of
    the sliding samples against the reference, velocity error RMS at most 0.3 mm/s (20 seeds ×
    40 s: 0.09-0.21 mm/s, docs/controller-tuning.md sections 16-17)."""
    sc = dataclasses.replace(SCENARIOS[bench], duration_s=12.0, tuning="smooth")
    m = run_one(sc, "adaptive", 3)
    assert m["reverse_motion_share"] <= 0.01
    assert m["sliding_velocity_error_rms_m_s"] <= 0.3e-3


#: where the fixed feed-forward's friction is 30 % off the bench's (issue #14: the adaptive law
#: ≥ 1.5× better there); 20 s each, the drift within them
MISMATCHED = {"drift": Scenario(duration_s=20.0, drift=(1.3, 10.0, 15.0), start_scale=0.7),
              "minus30": Scenario(duration_s=20.0, friction_scale=0.7),
              "plus30": Scenario(duration_s=20.0, friction_scale=1.3)}


def max_error(job: tuple[str, str, int]) -> float:
    """max |e| (m) of one run on a :data:`MISMATCHED` bench (worker of the tests below)."""
    bench, law, seed = job
    return run_one(MISMATCHED[bench], law, seed)["error_max_abs_m"]


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_adaptive_beats_feedforward_where_its_friction_is_off():
    """The drift (bench F_s, F_c +30 % over 10..15 s; the adaptive estimates start 30 % low)
    and the ±30 % benches, where the feed-forward keeps the nominal friction: on each, the
    adaptive law's worst max |e| over seeds 1-3 is at least 1.5× smaller than the
    feed-forward's (20 seeds × 40 s: 9.5×, 4.8× and 28.3×, README Results)."""
    jobs = [(bench, law, seed) for bench in MISMATCHED for law in ("feedforward", "adaptive")
            for seed in (1, 2, 3)]
    with ProcessPoolExecutor(2) as pool:
        errors = list(pool.map(max_error, jobs))
    worst: dict[tuple[str, str], float] = {}
    for (bench, law, _), e in zip(jobs, errors):
        worst[bench, law] = max(e, worst.get((bench, law), 0.0))
    for bench in MISMATCHED:
        assert worst[bench, "feedforward"] >= 1.5 * worst[bench, "adaptive"], (bench, worst)


@pytest.mark.slow
@target_missed("36-44 µm at the sine's turning points after the drift: the law's bristle length "
               "scale and the EKF's friction stay the file's (docs/controller-tuning.md 25)")
def test_adaptive_holds_the_nominal_bound_through_the_drift():
    """The nominal bench's 25 µm, through the drift (seeds 1-3 × 20 s): beyond issue #14's
    targets, which ask the drift for the ratio above and the friction estimate below."""
    assert max(max_error(("drift", "adaptive", seed)) for seed in (1, 2, 3)) < 25e-6


@pytest.mark.slow
@pytest.mark.parametrize("start", [0.7, 1.3])
def test_smooth_adaptive_estimate_converges_and_stays_off_its_bounds(start: float):
    """``--tuning smooth`` (docs/controller-tuning.md section 13), estimates started 30 % off:
    σ̂0 ends within 3 % of the truth, never near a projection bound (they scale with the
    start), the friction estimate within 10 N RMS of the bench's after 10 s, and the spool
    slides without reversals (at most 1 % of the sliding samples; 30 s, seed 1)."""
    from valvebench.analysis.run import run_metrics, run_tables_to_signals

    sc = Scenario(duration_s=30.0, start_scale=start, tuning="smooth")
    t = run_tables(sc, "adaptive", 1)
    m = run_metrics(run_tables_to_signals(t.state, t.sample, t.truth), sc.options)
    s0 = t.state["sigma0_hat_n_m"].to_numpy()
    lo, hi = (b * start for b in TUNING.adaptive.s0_bounds)
    assert abs(m["sigma0_hat_ratio"] - 1.0) < 0.03
    assert lo * 1.05 < s0.min() and s0.max() < hi * 0.95
    assert m["friction_estimate_error_rms_n"] <= 10.0
    assert m["reverse_motion_share"] <= 0.01


@pytest.mark.slow
def test_smooth_adaptive_estimate_follows_a_drift():
    """Bench F_s, F_c +30 % over 10..15 s, estimates started 30 % low: the friction estimate
    stays within 15 N RMS of the bench's through the drift, σ̂0 follows it (ends ≥ 1.25×
    the bench's σ0: in steady sliding σ̂0·ẑ0 carries the whole Stribeck curve); 30 s, seed 2."""
    m = run_one(Scenario(duration_s=30.0, drift=(1.3, 10.0, 15.0), start_scale=0.7,
                         tuning="smooth"), "adaptive", 2)
    assert m["friction_estimate_error_rms_n"] <= 15.0
    assert m["sigma0_hat_ratio"] >= 1.25


def settled_lags(job: tuple[str, int]) -> list[float]:
    """The dead-zone lags (s) of one nominal run's passages after the settling window (20 s:
    two passages; worker of the lag test)."""
    law, seed = job
    sc = Scenario(duration_s=20.0)
    return lags_after(run_one(sc, law, seed), sc.options.settle_s)


@pytest.mark.slow
@pytest.mark.timeout(600)
@target_missed("the preload lead that keeps the drift's break-away off the Stribeck slope, "
               "and the 10 µm freeze band: median passage 3.8 ms against the feed-forward's 2.5 "
               "(the same crossing plan) and the PID's 4.6 (docs/controller-tuning.md 21, 23)")
def test_adaptive_dead_zone_lag_no_longer_than_either_baseline():
    """Nominal bench, seeds 0-9 × 20 s, the passages after the settling window: the adaptive
    law's median dead-zone lag is no longer than the feed-forward's or the PID's."""
    laws = ("pid", "feedforward", "adaptive")
    jobs = [(law, seed) for law in laws for seed in range(10)]
    with ProcessPoolExecutor(2) as pool:
        lags = list(pool.map(settled_lags, jobs))
    median = {law: float(np.median([lag for (name, _), run in zip(jobs, lags) if name == law
                                    for lag in run])) for law in laws}
    assert median["adaptive"] <= min(median["pid"], median["feedforward"]), median


def test_linear_stability_predicts_the_simulated_smoothness():
    """controller.linear against the nonlinear bench: the stiff feed-forward loop (10^6 N/m,
    spectral radius > 1 about sliding at the paper sine's speeds) chatters, a soft one
    (10^5 N/m, T_d = 4 ms, radius < 1) slides; 12 s, seed 3, true velocity, both on the
    constant-velocity filter of ``--tuning stiff``."""
    from valvebench.controller.linear import plant_rows, sliding_radius
    from valvebench.daq.sim.params import load_params

    soft = ("feedforward.pid.k_p=1e5", "feedforward.pid.T_d=4e-3")
    rows = plant_rows(load_params()).values()
    stiff_pid = STIFF.feedforward.pid
    for pid, expect_stable in ((stiff_pid, False), (stiff_pid._replace(k_p=1e5, T_d=4e-3), True)):
        radius = max(sliding_radius(row, v, pid, STIFF.estimator, STIFF.period_s)
                     for row in rows for v in (1e-3, 2.36e-3))
        assert (radius < 1.0) == expect_stable
    stiff = run_one(Scenario(duration_s=12.0, tuning="stiff"), "feedforward", 3)
    smooth = run_one(Scenario(duration_s=12.0, tuning="stiff", tuning_set=soft), "feedforward", 3)
    assert stiff["reverse_motion_share"] > 0.2 and stiff["chatter_freq_hz"] > 100.0
    assert smooth["reverse_motion_share"] < 0.01
    assert smooth["chatter_rms_m"] < 0.5 * stiff["chatter_rms_m"]


@pytest.mark.parametrize("law", ["pid", "feedforward", "adaptive"])
def test_two_stage_bench_runs_closed_loop(law: str):
    m = run_one(Scenario(duration_s=6.0, fidelity="two_stage"), law, 1)
    assert math.isfinite(m["error_max_abs_m"]) and m["error_max_abs_m"] < 1e-3


def test_loop_rate_sets_the_sample_period_and_the_laws_period() -> None:
    """``Scenario.loop_rate_hz``: the bench samples and the law steps at that rate, the
    reference lead stays 1.5 periods (controller.tuning.at_loop_rate)."""
    t = run_tables(Scenario(duration_s=0.5, loop_rate_hz=2000.0), "adaptive", 0)
    dt = np.diff(t.sample["stamp_ns"].to_numpy()) * 1e-9
    assert np.allclose(dt, 0.5e-3)
    fast = at_loop_rate(TUNING, 2000.0)
    assert fast.period_s == 0.5e-3 and fast.adaptive.lead_s == pytest.approx(0.75e-3)
    assert fast.feedforward.lead_s == fast.lead_s == pytest.approx(0.75e-3)
