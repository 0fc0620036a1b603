"""controller.linear: the linearised sliding loop (docs/controller-tuning.md sections 11-12)."""

from __future__ import annotations

import numpy as np
import pytest

from valvebench.controller.linear import (StateWeights, augmented, open_loop_growth, plant_rows,
                                          state_feedback, state_feedback_radius)
from valvebench.daq.sim.params import load_params, scaled_friction

SLOPE_M_S = (2.36e-3, 5e-3, 8e-3, 12.5e-3)  # the Stribeck slope the PIDs cannot hold at 1 kHz


@pytest.fixture(scope="module")
def rows():
    return plant_rows(load_params())


def test_the_slope_is_open_loop_unstable(rows):
    assert all(open_loop_growth(rows["negative"], v) > 0 for v in SLOPE_M_S)
    assert open_loop_growth(rows["negative"], 0.5e-3) < 0


def test_the_command_in_flight_is_one_period_of_delay(rows):
    a, b = augmented(rows["positive"], 2.36e-3, 1e-3)
    assert a[4].tolist() == [0.0] * 5 and b[:, 0].tolist() == [0, 0, 0, 0, 1]
    assert a[3, 4] > 0  # w drives the amplifier force over the next period


def test_a_shorter_command_delay_matches_an_independent_integration(rows):
    """augmented(…, delay): the command in flight w drives the linear plant for ``delay``, the
    new command u for the rest of the period; against scipy's solve_ivp on the same
    continuous model with that piecewise input. ``delay`` = one period is the default."""
    from scipy.integrate import solve_ivp

    from valvebench.controller.linear import continuous

    row, v0, t, delay = rows["positive"], 2.36e-3, 1e-3, 0.3e-3
    assert all((x == y).all() for x, y in zip(augmented(row, v0, t, t), augmented(row, v0, t)))
    a, b = augmented(row, v0, t, delay)
    a_c, b_c = continuous(row, v0)
    s0, w, u = np.array([1e-6, 1e-4, 2e-7, 5.0]), 3.0, -7.0  # m, m/s, m, N; N, N
    piecewise = solve_ivp(lambda tau, s: a_c @ s + b_c[:, 0] * (w if tau < delay else u),
                          (0.0, t), s0, method="DOP853", rtol=1e-12, atol=1e-18,
                          t_eval=[t], first_step=1e-6, max_step=delay / 50)
    predicted = a @ np.append(s0, w) + b[:, 0] * u
    assert predicted[4] == u  # the new command is in flight next
    assert predicted[:4] == pytest.approx(piecewise.y[:, -1], rel=1e-6, abs=1e-15)


def test_less_command_delay_steadies_the_stiff_pid_but_not_on_the_slope(rows):
    """The paper sine's PID (``[pid]``) at 2.36 mm/s: radius 1.43 at one period's delay, 1.09
    at 0.3 ms, still unstable; the default law's soft PD keeps its radius at the sine's speeds
    and stays unstable on the Stribeck slope (docs/controller-tuning.md section 22)."""
    from valvebench.controller.linear import ekf_pid_radius, sliding_radius
    from valvebench.controller.tuning import load_tuning

    stiff, smooth = load_tuning("stiff"), load_tuning("smooth")
    row = rows["negative"]
    pid = [sliding_radius(row, 2.36e-3, stiff.pid, stiff.estimator, 1e-3, d)
           for d in (None, 0.5e-3, 0.3e-3)]
    assert pid[0] > pid[1] > pid[2] > 1.0
    soft = smooth.adaptive.pid
    for d in (None, 0.3e-3):
        assert ekf_pid_radius(row, row, 2.36e-3, soft, smooth.estimator, 1e-3, d) < 1.0
        assert ekf_pid_radius(row, row, 8e-3, soft, smooth.estimator, 1e-3, d) > 1.0


def test_state_feedback_on_its_own_model_is_stable_over_the_slope(rows):
    w = StateWeights()
    for row in rows.values():
        assert max(state_feedback_radius(row, row, v, 1e-3, w) for v in SLOPE_M_S) < 1.0
    k, gain = state_feedback(rows["positive"], 5e-3, 1e-3, w)
    assert k.shape == (1, 6) and gain.shape == (5, 1) and gain[4, 0] == 0.0  # w is known


def test_state_feedback_at_2_khz_survives_30_percent_friction_errors(rows):
    """Designed on the nominal bench, run on ±30 % benches: stable at 2 kHz, not at 1 kHz."""
    base, w = load_params(), StateWeights()

    def worst(scale: float, t: float) -> float:
        p = scaled_friction(base, fs=scale, fc=scale, sigma0=scale, sigma1=scale, sigma2=scale)
        true = plant_rows(p)
        return max(state_feedback_radius(true[d], rows[d], v, t, w)
                   for d in rows for v in SLOPE_M_S)

    assert all(worst(s, 0.5e-3) < 1.0 for s in (0.7, 1.3))
    assert worst(0.7, 1e-3) > 1.0


def test_the_smooth_tunings_pd_holds_the_paper_speeds_on_30_percent_benches():
    """``--tuning smooth`` (docs/controller-tuning.md section 13) on the constant-velocity
    filter: its integrator-free PD is stable about sliding up to 2.36 mm/s on the nominal and
    ±30 % benches; the soft loop of section 11 (10⁵ N/m, 4 ms) is not on −30 %. No
    integrator: no eigenvalue at 1."""
    from valvebench.controller.linear import sliding_radius
    from valvebench.controller.tuning import load_tuning

    t = load_tuning("smooth", overrides=["estimator.model=constant_velocity"])
    speeds = (0.5e-3, 1e-3, 2.36e-3)

    def worst(pid, f):
        benches = plant_rows(scaled_friction(load_params(), fs=f, fc=f, sigma0=f, sigma1=f,
                                             sigma2=f))
        return max(sliding_radius(row, v, pid, t.estimator, t.period_s)
                   for row in benches.values() for v in speeds)

    assert all(worst(t.adaptive.pid, f) < 0.995 for f in (0.7, 1.0, 1.3))
    assert worst(t.adaptive.pid._replace(k_p=1e5), 0.7) > 1.0


def test_the_smooth_pd_on_the_spool_ekf_is_stable_on_30_percent_benches(rows):
    """The same PD on the tuning's EKF (section 16), its model the nominal bench's, run on the
    nominal and ±30 % benches: stable up to 2.36 mm/s (largest radius 0.995, +30 %, negative
    side), and so is the stiffer PD of section 11 (10⁵ N/m, 4 ms) that the constant-velocity
    filter makes unstable on −30 %."""
    from valvebench.controller.linear import ekf_pid_radius
    from valvebench.controller.tuning import load_tuning

    t = load_tuning("smooth")

    def worst(pid, f):
        benches = plant_rows(scaled_friction(load_params(), fs=f, fc=f, sigma0=f, sigma1=f,
                                             sigma2=f))
        return max(ekf_pid_radius(benches[d], rows[d], v, pid, t.estimator, t.period_s)
                   for d in rows for v in (0.5e-3, 1e-3, 2.36e-3))

    assert all(worst(t.adaptive.pid, f) < 1.0 for f in (0.7, 1.0, 1.3))
    assert worst(t.adaptive.pid._replace(k_p=1e5), 0.7) < 1.0
