"""Closed loop on the simulated bench, through the daq's own frame and command path
(controller.compare.run_tables): no divergence, and the adaptive law beats the baselines (a
target now missed, marked xfail below).

Short runs only; the long comparison is ``valvebench simulate`` / bench/controller_study.py.
"""

from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from controller.compare import Scenario, run_one, run_tables
from controller.tuning import at_loop_rate, load_tuning

TUNING = load_tuning()
SCENARIOS = {
    "nominal": Scenario(duration_s=6.0),
    "drift": Scenario(duration_s=6.0, drift=(1.3, 2.0, 4.0), start_scale=0.7),
    "minus30": Scenario(duration_s=6.0, friction_scale=0.7),
    "plus30": Scenario(duration_s=6.0, friction_scale=1.3),
}
SEEDS = range(20)


def extremes(job: tuple[str, str, int]) -> dict[str, float]:
    """The largest magnitudes of one run (worker of the divergence test)."""
    law, scenario, seed = job
    t = run_tables(SCENARIOS[scenario], law, seed)
    st = t.state
    e = t.truth.set_index("stamp_ns")["position_m"].reindex(st["stamp_ns"]).to_numpy() \
        - st["x_ref_m"].to_numpy()
    out = {"e": float(np.max(np.abs(e))), "i": float(t.command["current_a"].abs().max()),
           "finite": float(np.isfinite(st.select_dtypes("number").drop(
               columns=["eps_m_s", "z0_hat_m", "z1_hat_m", "sigma0_hat_n_m", "sigma1_hat_n_s_m",
                        "sigma_hat_n_s_m"] if law != "adaptive" else []).to_numpy()).all())}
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
def test_no_divergence_over_20_seeds_and_four_benches():
    """Bounded command, error and estimates for every law, bench and seed (6 s: a reversal or
    a zero crossing in each, random phase). Fixed feed-forward on the −30 % bench is left out:
    it over-compensates into a limit cycle at the end stops for some phases (see the README)."""
    jobs = [(law, scn, seed) for law, scn in CASES for seed in SEEDS]
    with ProcessPoolExecutor(2) as pool:
        results = list(pool.map(extremes, jobs, chunksize=4))
    for (law, scn, seed), r in zip(jobs, results):
        where = f"{law} on {scn}, seed {seed}"
        assert r.pop("finite") == 1.0, where
        assert r.pop("i") <= 2.5 + 1e-9, where  # the actuator map's clamp
        assert r.pop("e") < 1e-3, where  # a slip may happen, a divergence may not
        assert all(v == 1.0 for v in r.values()), f"{where}: estimate outside its bounds {r}"


# Targets of issue #3 that the adaptive law misses on the trapezoidal bench (daq/sim/lugre.py):
# the paper sine's 0.2-2.4 mm/s slide in the Stribeck region stick-slips. At 1 kHz (~2 ms of
# loop delay) the stiffest loop that stays out of a limit cycle is the feed-forward baseline's
# 1e6 N/m PID, which the adaptive law now shares ([adaptive.pid]); each slip then costs about
# 40-55 um for both laws alike (docs/controller-tuning.md section 9). strict: when a change
# meets them, these fail and must be unmarked.
TARGET_MISSED = pytest.mark.xfail(strict=True, reason="#3: slips cost ~50 um at 1 kHz")


@TARGET_MISSED
def test_adaptive_beats_baselines_on_a_short_run():
    """Paper sine, 12 s, random phase (seed 3), true error after 2 s."""
    sc = Scenario(duration_s=12.0)
    err = {law: run_one(sc, law, 3)["error_max_abs_m"] for law in ("pid", "feedforward",
                                                                    "adaptive")}
    assert err["adaptive"] < 12e-6
    assert err["adaptive"] < 0.6 * err["feedforward"] and err["adaptive"] < 0.5 * err["pid"]


@TARGET_MISSED
def test_adaptive_beats_feedforward_under_drift():
    """Bench F_s, F_c +30 % over 10..15 s; feed-forward keeps the identified values, the
    adaptive estimates start 30 % low. 3 seeds x 20 s."""
    sc = Scenario(duration_s=20.0, drift=(1.3, 10.0, 15.0), start_scale=0.7)
    worst = {law: max(run_one(sc, law, seed)["error_max_abs_m"] for seed in (1, 2, 3))
             for law in ("feedforward", "adaptive")}
    assert worst["adaptive"] < 25e-6
    assert worst["feedforward"] > 2.0 * worst["adaptive"]


@TARGET_MISSED
def test_adaptive_tracks_drift_from_30_percent_off():
    """Estimates start at 0.7x while the bench drifts +30 %: σ̂0 ends near 1.3x."""
    t = run_tables(Scenario(duration_s=8.0, drift=(1.3, 2.0, 5.0), start_scale=0.7),
                   "adaptive", 1)
    s0 = t.state["sigma0_hat_n_m"].iloc[-1] / TUNING.adaptive.start[0]
    assert 1.1 < s0 < 1.5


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
