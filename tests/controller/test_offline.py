"""Closed loop on the real simulated bench: no divergence, and the adaptive law beats the baselines.

Short runs only (the long study is bench/controller_study.py).
"""

import math
import random

import numpy as np
import pytest

from controller import offline
from controller.actuator import MapState, main_stage_current, two_stage_current
from controller.laws import adaptive
from controller.profiles import paper_sine
from controller.tuning import load_tuning, make_law
from daq.sim.params import load_params, scaled_friction, with_drift
from daq.sim.plant import make_plant

TUNING = load_tuning()
BENCH = load_params()
SCENARIOS = {
    "nominal": BENCH,
    "drift": with_drift(BENCH, 1.3, 1.3, 1.0, 3.0),
    "minus30": scaled_friction(BENCH, 0.7, 0.7, 1.0, 0.7, 0.7, 0.7),
    "plus30": scaled_friction(BENCH, 1.3, 1.3, 1.0, 1.3, 1.3, 1.3),
}
MAIN = offline.Actuator(main_stage_current, TUNING.main_stage_map, MapState())
TWO = offline.Actuator(two_stage_current, TUNING.two_stage_map, MapState())


def _run(law_name: str, bench, seed: int, duration: float, phase: float,
         actuator=MAIN, fidelity=None, tuning=TUNING) -> offline.Result:
    plant = make_plant(bench, seed, fidelity=fidelity)
    profile = paper_sine(duration, phase)
    return offline.simulate(plant, make_law(law_name, tuning), profile, actuator,
                            tuning.estimator)


def _max_err(r: offline.Result) -> float:
    lo, hi = offline.error_band(r)
    return max(-lo, hi)


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("law", ["pid", "feedforward", "adaptive"])
def test_no_divergence(law: str, scenario: str) -> None:
    """Three seeds, a reversal and a zero crossing in an 8 s run: everything stays bounded."""
    for seed in (1, 2, 3):
        r = _run(law, SCENARIOS[scenario], seed, 8.0, 1.2 + 0.3 * seed)
        assert np.all(np.isfinite(r.u)) and np.all(np.abs(r.current) <= 2.5)
        assert _max_err(r) < 1e-3  # bounded: a slip may happen on a mistuned bench, not divergence
        assert np.all(np.abs(r.v_hat) < 0.1)
        for name in ("s0", "s1", "s"):
            if name in r.state:
                b = getattr(TUNING.adaptive, {"s0": "s0_bounds", "s1": "s1_bounds",
                                              "s": "s_bounds"}[name])
                assert np.all((r.state[name] >= b[0]) & (r.state[name] <= b[1]))


def test_one_sample_delay_and_result_shape() -> None:
    r = _run("adaptive", BENCH, 0, 0.05, 0.0)
    assert r.t.shape == r.u.shape == r.x_true.shape == (50,)
    assert r.t[1] - r.t[0] == pytest.approx(1e-3)
    assert set(adaptive.AdaptiveState._fields) <= set(r.state)


def test_adaptive_beats_baselines_on_a_short_run() -> None:
    """Paper sine, phase 0, 12 s (a reversal at 5 s, a zero crossing at 10 s), true error."""
    err = {law: _max_err(_run(law, BENCH, 3, 12.0, 0.0)) for law in
           ("pid", "feedforward", "adaptive")}
    assert err["adaptive"] < 12e-6
    assert err["adaptive"] < 0.6 * err["feedforward"] and err["adaptive"] < 0.5 * err["pid"]


def test_adaptive_beats_feedforward_under_drift() -> None:
    """Bench F_s, F_c +30 % over 10..15 s; feed-forward keeps the identified values, the adaptive
    estimates start 30 % low. 4 seeds x 30 s, random phase (the study: 8 x 40 s gives 3.3x)."""
    bench = with_drift(BENCH, 1.3, 1.3, 10.0, 15.0)
    tu = TUNING._replace(adaptive=adaptive.scaled_start(TUNING.adaptive, 0.7))
    worst = {}
    for law in ("feedforward", "adaptive"):
        worst[law] = max(_max_err(_run(law, bench, seed, 30.0, random.Random(seed).uniform(
            0.0, 2.0 * math.pi), tuning=tu)) for seed in (1, 2, 3, 4))
    assert worst["adaptive"] < 25e-6
    assert worst["feedforward"] > 2.5 * worst["adaptive"]


def test_adaptive_tracks_drift_from_30_percent_off() -> None:
    """Estimates start at 0.7x while the bench drifts +30 %: σ̂0 ends near 1.3x and e stays small."""
    tu = TUNING._replace(adaptive=adaptive.scaled_start(TUNING.adaptive, 0.7))
    r = _run("adaptive", with_drift(BENCH, 1.3, 1.3, 2.0, 5.0), 1, 8.0, 0.0, tuning=tu)
    s0 = r.state["s0"][-1] / TUNING.adaptive.start[0]
    assert 1.1 < s0 < 1.5
    assert _max_err(r) < 60e-6  # a 15 %/s drift; the study's 6 %/s drift gives less


@pytest.mark.parametrize("law", ["pid", "feedforward", "adaptive"])
def test_two_stage_bench_runs_closed_loop(law: str) -> None:
    r = _run(law, BENCH, 1, 6.0, 0.0, actuator=TWO, fidelity="two_stage")
    assert np.all(np.isfinite(r.u)) and _max_err(r) < 1e-3
    assert math.isfinite(r.x_true[-1])
