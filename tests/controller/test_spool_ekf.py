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


def open_loop(duration_s: float = 6.0, latency_s: float = 0.0,
              delays: tuple[float | None, ...] = (None,)) -> np.ndarray:
    """Rows (t, x, v, v̂ of the constant-velocity filter, then v̂ of an EKF per ``delays``)
    with the bench driven by a force of its own: a 0.5 Hz sine that breaks the spool away each
    half period, with a 7 Hz sine on top; stick-slip at up to ~0.1 m/s and stops at the centre.
    ``latency_s``: the bench config's ``command_latency_s``."""
    est, cur_map = SMOOTH.estimator, SMOOTH.main_stage_map
    bench = OfflineBench(make_plant(load_params(), seed=3),
                         load_bench_config(command_latency_s=latency_s))
    ekfs = [SpoolEKF(est.spool, est.q, est.r_m2, cur_map, command_delay_s=d) for d in delays]
    kf = VelocityKF(est.q, est.r_m2)
    rows = []
    for k in range(round(duration_s / 1e-3)):
        sample, truth, t = bench.sample, bench.truth(), k * 1e-3
        v_hat = [kf.step(t, sample.position_m).v] + [e.step(t, sample.position_m).v for e in ekfs]
        force = 260.0 * math.sin(math.pi * t) + 40.0 * math.sin(14.0 * math.pi * t)
        current, _ = main_stage_current(force, 0.0, 1e-3, MapState(), cur_map)
        for ekf in ekfs:
            ekf.commanded(current)
        bench.command(AmplifierCommand(k + 1, sample.seq, 0, current, True))
        rows.append((t, truth.position_m, truth.velocity_m_s, *v_hat))
    return np.array(rows)


def _rms(estimate: np.ndarray, v: np.ndarray, where: np.ndarray) -> float:
    return float(np.sqrt(np.mean((estimate[where] - v[where]) ** 2)))


def test_the_force_model_estimates_the_velocity_far_better_than_constant_velocity():
    """Away from the centre (|x| > 50 µm) the EKF's v̂ error is below 0.3× the
    constant-velocity filter's on the same samples (measured 0.52 against 3.19 mm/s RMS),
    and smaller overall, the preload's stops at the centre included (2.4 against 4.4)."""
    t, x, v, kf, ekf = open_loop().T
    settled = t > 0.5
    far = settled & (np.abs(x) > 50e-6)
    assert far.mean() > 0.5 and np.abs(v[settled]).max() > 0.05  # it did slide, and slip
    assert _rms(ekf, v, far) < 0.3 * _rms(kf, v, far)
    assert _rms(ekf, v, settled) < _rms(kf, v, settled)


def test_the_ekf_told_when_a_command_takes_over_estimates_the_velocity_better():
    """A bench whose amplifier applies each command 0.3 ms after its sample: the EKF told so
    (``command_delay_s``, from the bench config's ``command_latency_s``) against one that predicts the
    default one-period delay. Away from the centre: 0.09 against 0.24 mm/s RMS."""
    t, x, v, _, told, untold = open_loop(latency_s=0.3e-3, delays=(0.3e-3, None)).T
    far = (t > 0.5) & (np.abs(x) > 50e-6)
    assert far.mean() > 0.5
    assert _rms(told, v, far) < 0.6 * _rms(untold, v, far)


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
        load_tuning("stiff", overrides=["estimator.model=lugre"])  # the stiff file has none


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


def test_without_a_tuning_the_two_stage_bench_runs_the_stiff_loops():
    """The smooth loops were designed on the main-stage bench; behind the two-stage bench's
    pressure loop they are not stable (docs/controller-tuning.md section 19)."""
    import argparse

    from valvebench.controller.cli import tuning_from
    from valvebench.controller.setup import load_named_profile
    from valvebench.controller.tuning import PACKAGED

    def source(**kw) -> str:
        return tuning_from(argparse.Namespace(tuning=None, friction=None, set=[], **kw)).source

    assert source() == source(fidelity="main_stage") == str(PACKAGED["smooth"])
    assert source(fidelity="two_stage") == str(PACKAGED["stiff"])
    profile = load_named_profile("paper_sine")
    stiff = load_tuning("stiff")
    assert make_loop("adaptive", profile, fidelity="two_stage").cfg.law.params == stiff.adaptive


def test_the_ekf_filters_for_the_friction_model_laws_on_the_main_stage_only():
    """The EKF's force is the main-stage actuator's (the two-stage bench's is its pressure
    loop's), and its friction model is the laws' (the PID has none: on the EKF a bench off the
    model fooled it, docs/controller-tuning.md section 19); elsewhere the loop filters as
    ``--set estimator.model=constant_velocity`` does."""
    from valvebench.controller.setup import load_named_profile

    profile = load_named_profile("paper_sine")
    cv = load_tuning("smooth", overrides=["estimator.model=constant_velocity"])
    assert cv.estimator.spool is None
    for law in ("pid", "feedforward", "adaptive"):
        assert make_loop(law, profile, SMOOTH, fidelity="two_stage").cfg.estimator == cv.estimator
    assert make_loop("pid", profile, SMOOTH).cfg.estimator == cv.estimator
    for law in ("feedforward", "adaptive"):
        assert make_loop(law, profile, SMOOTH).cfg.estimator == SMOOTH.estimator


def test_the_ekf_follows_a_stiff_loop_saturated_on_a_step(tmp_path):
    """The stiff PID (10⁶ N/m) on a 3 mm step that rises in 1 ms asks 3000 N: the current
    saturates and the spool bangs at up to ~1.4 m/s, where the bristle's rate |v|/g is ~3·10⁴ /s.
    RK4 on the fixed 0.125 ms substeps diverged to NaN there (a remote PID run that started with
    the spool 3 mm off, when the PID still filtered with the EKF); split, the EKF fed that run's
    samples and commands stays finite and follows no worse than the loop's own filter. (The
    bench's saturation guard would trip that run at 0.22 s: it is switched off here.)"""
    from valvebench.controller.setup import load_named_profile
    from valvebench.controller.simulate import run_offline

    step = tmp_path / "step.toml"
    step.write_text('[profile]\nkind = "steps"\nlevels = [[0.05, 3.0e-3], [0.25, 0.0]]\n'
                    "rise_s = 1.0e-3\nduration_s = 0.4\n")
    loop = make_loop("pid", load_named_profile(str(step)), load_tuning("stiff"))
    unguarded = {"watchdog.saturated_s": 0.25, "watchdog.saturation_window_s": 0.25}
    t = run_offline(loop, make_plant(load_params(), seed=0), load_bench_config(None, **unguarded))
    truth = t.truth.set_index("stamp_ns")["position_m"]
    assert truth.diff().abs().max() > 1e-3  # over 1 m/s: the regime that diverged
    est = SMOOTH.estimator
    ekf = SpoolEKF(est.spool, est.q, est.r_m2, SMOOTH.main_stage_map)
    current = t.command.set_index("sample_seq")["current_a"]
    x_hat = []
    for sample in t.sample.itertuples():
        x_hat.append(ekf.step(sample.stamp_ns * 1e-9, float(sample.position_m)).x)
        ekf.commanded(float(current[sample.seq]))
    x = truth.reindex(t.sample["stamp_ns"]).to_numpy()
    loop_err = np.abs(t.state["x_hat_m"].to_numpy()
                      - truth.reindex(t.state["stamp_ns"]).to_numpy()).max()
    assert np.isfinite(x_hat).all() and np.abs(np.array(x_hat) - x).max() <= loop_err


def test_the_pid_on_a_bench_off_the_model_stays_bounded():
    """The −30 % bench (every friction parameter 0.7×), PID, seed 7, 2.5 s. In the ramp-in the
    spool slips at 40 mm/s where the EKF's nominal model holds it stuck; the EKF trusted its
    model (x̂ 1 mm off the LVDT), and the PID on it fell into a ±3 mm limit cycle at 2.5 A. The
    PID has no friction model and now filters without one (docs/controller-tuning.md 19)."""
    from valvebench.controller.compare import Scenario, run_tables

    t = run_tables(Scenario(duration_s=2.5, friction_scale=0.7), "pid", 7)
    x = t.truth.set_index("stamp_ns")["position_m"].reindex(t.state["stamp_ns"]).to_numpy()
    assert np.abs(x - t.state["x_ref_m"].to_numpy()).max() < 0.2e-3
    assert np.abs(t.state["x_hat_m"].to_numpy() - x).max() < 50e-6
