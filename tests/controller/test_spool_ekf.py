"""The spool's extended Kalman filter (controller.spool_ekf) against the simulated bench, which
integrates its own model (trapezoidal substeps, the set-valued preload) and its own noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from valvebench.controller.actuator import MapState, main_stage_current
from valvebench.controller.estimator import VelocityKF
from valvebench.controller.setup import make_loop
from valvebench.controller.spool_ekf import SpoolEKF
from valvebench.controller.tuning import TuningError, load_tuning
from valvebench.daq.config import load_bench_config
from valvebench.daq.sim.offline import OfflineBench
from valvebench.daq.sim.params import load_params
from valvebench.daq.sim.plant import make_plant
from valvebench.daq.wire import AmplifierCommand

SMOOTH = load_tuning("smooth", overrides=["estimator.model=lugre"])


def open_loop(duration_s: float = 6.0) -> np.ndarray:
    """Rows (t, x, v, v̂ of the EKF, v̂ of the constant-velocity filter) with the bench driven
    by a force of its own: a 0.5 Hz sine that breaks the spool away each half period, with a
    7 Hz sine on top; stick-slip at up to ~0.1 m/s and stops at the centre."""
    est, cur_map = SMOOTH.estimator, SMOOTH.main_stage_map
    bench = OfflineBench(make_plant(load_params(), seed=3), load_bench_config())
    ekf, kf = SpoolEKF(est.spool, est.q, est.r_m2, cur_map), VelocityKF(est.q, est.r_m2)
    rows = []
    for k in range(round(duration_s / 1e-3)):
        sample, truth, t = bench.sample, bench.truth(), k * 1e-3
        a, b = ekf.step(t, sample.position_m), kf.step(t, sample.position_m)
        force = 260.0 * math.sin(math.pi * t) + 40.0 * math.sin(14.0 * math.pi * t)
        current, _ = main_stage_current(force, 0.0, 1e-3, MapState(), cur_map)
        ekf.commanded(current)
        bench.command(AmplifierCommand(k + 1, sample.seq, 0, current, True))
        rows.append((t, truth.position_m, truth.velocity_m_s, a.v, b.v))
    return np.array(rows)


def test_the_force_model_estimates_the_velocity_far_better_than_constant_velocity():
    """Away from the centre (|x| > 50 µm) the EKF's v̂ error is below 0.3× the
    constant-velocity filter's on the same samples (measured 0.52 against 3.19 mm/s RMS),
    and smaller overall, the preload's stops at the centre included (2.4 against 4.4)."""
    r = open_loop()
    t, x, v, ekf, kf = r.T
    rms = lambda a, m: float(np.sqrt(np.mean((a[m] - v[m]) ** 2)))  # noqa: E731
    settled = t > 0.5
    far = settled & (np.abs(x) > 50e-6)
    assert far.mean() > 0.5 and np.abs(v[settled]).max() > 0.05  # it did slide, and slip
    assert rms(ekf, far) < 0.3 * rms(kf, far)
    assert rms(ekf, settled) < rms(kf, settled)


def test_a_repeated_stamp_or_a_nan_sample_leaves_the_estimate_unchanged():
    est = SMOOTH.estimator
    ekf = SpoolEKF(est.spool, est.q, est.r_m2, SMOOTH.main_stage_map)
    ekf.step(0.0, 1e-3)
    first = ekf.step(1e-3, 1e-3)
    assert ekf.step(1e-3, 2e-3) == first
    assert ekf.step(2e-3, math.nan) == first
    assert ekf.step(2e-3, 1e-3).t_s == 2e-3


def test_the_ekf_is_the_smooth_tunings_estimator_and_needs_its_table():
    assert SMOOTH.estimator.spool is not None
    assert load_tuning("smooth").estimator.spool == SMOOTH.estimator.spool  # its default
    cv = load_tuning("smooth", overrides=["estimator.model=constant_velocity"])
    assert cv.estimator.spool is None and cv.estimator.q == SMOOTH.estimator.q
    with pytest.raises(TuningError, match=r"\[estimator.lugre\]"):
        load_tuning(overrides=["estimator.model=lugre"])  # the packaged default has no model


@pytest.mark.parametrize("assignment,message", [
    ("estimator.model=kalman", "must be one of"),
    ("estimator.lugre.substeps=0", "substeps"),
    ("estimator.lugre.substeps=2.5", "whole number"),
    ("estimator.lugre.q_dd=1", "unknown key"),
    ("estimator.lugre.q_d=-1", "q_d"),
])
def test_bad_estimator_settings_are_refused_by_name(assignment: str, message: str):
    with pytest.raises(TuningError, match=message):
        load_tuning("smooth", overrides=["estimator.model=lugre", assignment])


def test_the_ekf_is_refused_on_the_two_stage_bench():
    """Its force is the main-stage actuator's; the two-stage bench's is its pressure loop's."""
    from valvebench.controller.setup import load_named_profile

    with pytest.raises(TuningError, match="two_stage"):
        make_loop("adaptive", load_named_profile("paper_sine"), SMOOTH, fidelity="two_stage")
