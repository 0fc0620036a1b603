"""Pure law steps: deterministic, bounded, the sign conventions, and the friction file."""

import math
import random

import pytest

from controller.laws import adaptive, common, feedforward, pid
from controller.laws.friction import PAPER, FrictionFileError, g, load_friction
from controller.tuning import load_tuning, make_law

T = 1e-3
TUNING = load_tuning()


def _meas(rnd: random.Random) -> common.Meas:
    x = rnd.uniform(-8e-3, 8e-3)
    v = rnd.uniform(-5e-3, 5e-3)
    return common.Meas(x + rnd.gauss(0, 1e-6), x, v + rnd.gauss(0, 5e-4), x + rnd.gauss(0, 2e-5),
                       v, rnd.uniform(-1e-2, 1e-2), x + 1.5e-3 * v, v, 0.0)


@pytest.mark.parametrize("name", ["pid", "feedforward", "adaptive"])
def test_step_is_deterministic_and_bounded(name: str) -> None:
    law = make_law(name, TUNING)
    runs = []
    for _ in range(2):
        rnd, st, out = random.Random(7), law.initial, []
        for k in range(3000):
            u, st = law.step(k * T, T, _meas(rnd), st, law.params)
            out.append(u)
        runs.append((out, st))
    assert runs[0] == runs[1]
    assert all(math.isfinite(u) and abs(u) < 2e4 for u in runs[0][0])


def test_pid_acts_on_reference_minus_feedback() -> None:
    p = TUNING.pid._replace(freeze_band_m=10e-6)
    m = common.Meas(0.0, 0.0, 0.0, 20e-6, 0.0, 0.0, 10e-6, 0.0, 0.0)
    u, s = pid.step(0.0, T, m, pid.PIDState(), p)
    assert u > 0 and s.integral == pytest.approx(20e-6 * T)
    frozen = m._replace(x_d=5e-6)  # inside the 10 um freeze band: integrator held
    assert pid.step(0.0, T, frozen, s, p)[1].integral == s.integral


def test_adaptive_state_exposes_published_fields() -> None:
    law = make_law("adaptive", TUNING)
    m = common.Meas(1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 0.0, 1e-3, 1e-3, 0.0)
    u, st = law.step(0.0, T, m, law.initial, law.params)
    for f in ("x_hat", "v_hat", "eps", "z0", "z1", "s0", "s1", "s", "u"):
        assert math.isfinite(getattr(st, f))
    assert st.u == u and st.x_hat == 1e-3
    assert st.z0 > 0  # driven by the desired velocity (positive)


def test_adaptive_projection_holds_bounds() -> None:
    p = TUNING.adaptive._replace(r0=1e20, r1=1e20, r2=1e20)
    st, rnd = adaptive.initial_state(p), random.Random(2)
    for k in range(2000):
        _, st = adaptive.step(k * T, T, _meas(rnd), st, p)
        assert p.s0_bounds[0] <= st.s0 <= p.s0_bounds[1]
        assert p.s1_bounds[0] <= st.s1 <= p.s1_bounds[1]
        assert p.s_bounds[0] <= st.s <= p.s_bounds[1]


def test_preload_flips_after_the_crossing_never_before() -> None:
    v, lead, delay = -2e-3, 1.5e-3, 0.2e-3

    def at(x_now: float) -> float:  # reference x_d(t_k) = x_now moving at v
        m = common.Meas(0, 0, 0, x_now, v, 0, x_now + v * lead, v, 0)
        return common.preload_sign(m, 1.0, lead, delay, T)[0]
    # the command acts over [t_k + T, t_k + 2T]; the delayed crossing at t_k + x/|v| + delay
    assert at(4e-6) == 1.0  # crossing + delay after the window
    assert at(-1e-6) == -1.0  # whole window after crossing + delay
    assert at(1.5e-6) == -1.0  # crossing + delay (0.95 ms) before the window starts
    mid = at(2.5e-6)  # crossing + delay (1.45 ms) inside the window: time-averaged sign
    assert mid == pytest.approx(-0.1)  # 0.45 ms of +1, 0.55 ms of -1


def test_feedforward_matches_lugre_steady_state() -> None:
    z, v = 0.0, 2e-3
    for _ in range(2000):
        f, z = feedforward.lugre_ff(z, v, PAPER, 0.0, T)
    d = PAPER.positive
    assert f == pytest.approx(d.sigma0 * g(PAPER, v) + d.sigma2 * v, rel=1e-9)


def test_friction_file_round_trip_and_errors(tmp_path) -> None:
    fr = load_friction(TUNING.source.replace("tuning.toml", "friction_paper.toml"))
    assert fr == PAPER
    bad = tmp_path / "f.toml"
    bad.write_text("[positive]\nF_s = 1.0\nF_c = 2.0\nv_s = 0.01\nsigma0 = 1e6\n"
                   "sigma1 = 1.0\nsigma2 = 1.0\n[negative]\nF_s = 1.0\n")
    with pytest.raises(FrictionFileError, match=r"f\.toml.*F_s"):
        load_friction(bad)
    bad.write_text("[positive]\nF_s = 'x'\n")
    with pytest.raises(ValueError, match=r"f\.toml.*'F_s'"):
        load_friction(bad)
    with pytest.raises(FrictionFileError, match="nope.toml"):
        load_friction(tmp_path / "nope.toml")


def test_tuning_errors_name_file_and_key(tmp_path) -> None:
    from controller.tuning import DEFAULT, TuningError
    text = DEFAULT.read_text().replace("gamma0 = 0.03", "gamma0 = -1.0")
    bad = tmp_path / "tuning.toml"
    bad.write_text(text)
    (tmp_path / "friction_paper.toml").write_text(
        (DEFAULT.parent / "friction_paper.toml").read_text())
    with pytest.raises(TuningError, match=r"tuning\.toml.*'gamma0'"):
        load_tuning(bad)
