"""Pure law steps: deterministic, bounded, the sign conventions, and the friction file."""

import math
import random
import re

import pytest

from valvebench.controller.laws import adaptive, common, feedforward, identify, pid
from valvebench.controller.laws.friction import PAPER, FrictionFileError, g, load_friction
from valvebench.controller.tuning import load_tuning, make_law

T = 1e-3
TUNING = load_tuning("stiff")  # the file these tests edit; the default lays smooth over it
FRICTION_PAPER = TUNING.source.replace("tuning.toml", "friction_paper.toml")


def _meas(rnd: random.Random) -> common.Meas:
    x = rnd.uniform(-8e-3, 8e-3)
    v = rnd.uniform(-5e-3, 5e-3)
    return common.Meas(x + rnd.gauss(0, 1e-6), x, v + rnd.gauss(0, 5e-4), x + rnd.gauss(0, 2e-5),
                       v, rnd.uniform(-1e-2, 1e-2), x + 1.5e-3 * v, v, 0.0)


@pytest.mark.parametrize("name", ["pid", "feedforward", "adaptive", "identify"])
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


def test_adaptive_friction_estimate_fades_in_over_ramp_s() -> None:
    """w(t) = min(1, t/ramp_s) weights σ̂0·ẑ0 − σ̂1·h·ẑ1 + σ̂·v_r; nothing else depends on t."""
    p = TUNING.adaptive
    assert p.ramp_s > 0
    m = common.Meas(1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 0.0, 1e-3, 1e-3, 0.0)
    st = adaptive.initial_state(p)._replace(z0=2e-5, z1=1e-5)
    u = lambda t, q: adaptive.step(t, T, m, st, q)[0]  # noqa: E731
    full = lambda t: u(t, p._replace(ramp_s=0.0))  # noqa: E731
    d0 = full(0.0) - u(0.0, p)
    assert abs(d0) > 10.0  # the whole estimate (N) is missing at t = 0
    assert full(p.ramp_s / 2) - u(p.ramp_s / 2, p) == pytest.approx(d0 / 2)
    assert u(p.ramp_s, p) == full(p.ramp_s) and u(3 * p.ramp_s, p) == full(3 * p.ramp_s)


def test_adaptive_stiffness_comes_from_its_pid_or_from_k_lambda() -> None:
    """With [adaptive.pid] the position gain is the PID's k_p·(1 + T/T_i); without it, the
    paper's k·λ − k_mk (on x̂). Observer injection off, so ε enters only through the law."""
    p = TUNING.adaptive._replace(gamma0=0.0, gamma1=0.0, freeze_band_m=0.0)
    assert p.pid is not None
    m = common.Meas(1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 0.0, 1e-3, 1e-3, 0.0)
    st, dx = adaptive.initial_state(p), 1e-6

    def gain(q: adaptive.AdaptiveParams) -> float:
        up = adaptive.step(0.0, T, m._replace(x_hat=m.x_hat + dx), st, q)[0]
        return -(up - adaptive.step(0.0, T, m, st, q)[0]) / dx

    assert gain(p) == pytest.approx(p.pid.k_p * (1 + T / p.pid.T_i), rel=1e-6)
    paper = p._replace(pid=None)
    assert gain(paper) == pytest.approx(p.k * p.lam - p.model.k_mk, rel=1e-6)


def test_preload_flips_after_the_crossing_never_before() -> None:
    v, lead, delay = -2e-3, 1.5e-3, 0.2e-3

    def at(x_now: float, lead: float = lead) -> float:  # reference x_d(t_k) = x_now moving at v
        m = common.Meas(0, 0, 0, x_now, v, 0, x_now + v * lead, v, 0)
        return common.preload_sign(m, 1.0, delay, T)[0]
    # the command acts over [t_k + T, t_k + 2T]; the delayed crossing at t_k + x/|v| + delay
    assert at(4e-6) == 1.0  # crossing + delay after the window
    assert at(-1e-6) == -1.0  # whole window after crossing + delay
    assert at(1.5e-6) == -1.0  # crossing + delay (0.95 ms) before the window starts
    mid = at(2.5e-6)  # crossing + delay (1.45 ms) inside the window: time-averaged sign
    assert mid == pytest.approx(-0.1)  # 0.45 ms of +1, 0.55 ms of -1
    # an amplifier applying 0.3 ms after the sample (lead 0.8 ms): over [t_k + 0.3, t_k + 1.3] ms
    assert at(2.5e-6, lead=0.8e-3) == 1.0  # crossing + delay (1.45 ms) after that window
    assert at(1.5e-6, lead=0.8e-3) == pytest.approx(0.3)  # at 0.95 ms: 0.65 ms of +1, 0.35 of -1


def test_adaptive_preload_step_through_inverse_lag_is_deadbeat() -> None:
    """The F_mk0 factor sequence, lag-inverted, then through the bench's first-order lag (exact
    over each held period) reaches every commanded factor at the end of its period."""
    tau = TUNING.adaptive.preload_lag_s
    assert tau > 0
    a = math.exp(-T / tau)
    seq = [1.0, 1.0, 0.415, -1.0, -1.0, -1.0, 0.3, 1.0]
    force, last = 1.0, 1.0
    for f in seq:
        c = f + adaptive.preload_lead(f, last, tau, T)
        force = a * force + (1 - a) * c
        last = f
        assert force == pytest.approx(f, abs=1e-12)
    assert adaptive.preload_lead(-1.0, 1.0, 0.0, T) == 0.0  # no lag: plain flip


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
    from valvebench.controller.tuning import PACKAGED, TuningError
    STIFF = PACKAGED["stiff"]
    text = STIFF.read_text().replace("gamma0 = 0.03", "gamma0 = -1.0")
    bad = tmp_path / "tuning.toml"
    bad.write_text(text)
    (tmp_path / "friction_paper.toml").write_text(
        (STIFF.parent / "friction_paper.toml").read_text())
    with pytest.raises(TuningError, match=r"tuning\.toml.*'gamma0'"):
        load_tuning(bad)
    misspelt = re.sub(r"(?m)^(\[adaptive\.pid\].*)$", r"\1\nT_j = 0.1", STIFF.read_text())
    bad.write_text(misspelt)  # T_i misspelt: refused, not left at the default
    with pytest.raises(TuningError, match=r"tuning\.toml: unknown key\(s\) \['adaptive\.pid\.T_j'\]"):
        load_tuning(bad)


def _at(x_d: float, x_hat: float, v_d: float = 0.0) -> common.Meas:
    return common.Meas(x_hat, x_hat, 0.0, x_d, v_d, 0.0, x_d, v_d, 0.0)


def test_pid_derivative_fades_in_with_reference_speed() -> None:
    p = TUNING.identify.law.pid
    assert p.d_speed_m_s > 0
    def d_term(v_d: float) -> float:
        m = common.Meas(0.0, 0.0, 0.0, 0.0, v_d, 0.0, 0.0, v_d, 0.0)
        return pid.pid_force(0.0, T, m, 0.0, p._replace(T_i=math.inf))[0]
    full = p.k_p * p.T_d
    assert d_term(2 * p.d_speed_m_s) == pytest.approx(full * 2 * p.d_speed_m_s)
    assert d_term(p.d_speed_m_s / 2) == pytest.approx(full * p.d_speed_m_s / 2 / 2)


def test_identify_law_freezes_at_rest_and_steps_in_open_loop() -> None:
    p = TUNING.identify.law
    rnd, s = random.Random(3), identify.IdentifyState()
    for k in range(int(p.hold_after_s / T) + 200):  # at rest at 3 mm, noisy feedback
        u, s = identify.step(k * T, T, _at(3e-3, 3e-3 + rnd.gauss(0, 1e-6)), s, p)
    assert s.x_hold == 3e-3
    frozen = [identify.step(0.0, T, _at(3e-3, 3e-3 + rnd.gauss(0, 1e-6)), s, p)[0]
              for _ in range(5)]
    assert len(set(frozen)) == 1  # the noise no longer reaches the command
    u_step, _ = identify.step(0.0, T, _at(3e-3 - 5e-6, 3e-3), s, p)
    assert u_step - frozen[0] == pytest.approx(-p.k_step_n_m * 5e-6)
    # the spool breaks away (or the reference moves on): closed loop again, bumplessly
    u_closed, s2 = identify.step(0.0, T, _at(3e-3, 3e-3 + 2 * p.open_band_m), s, p)
    assert s2.x_hold is None and abs(u_closed - frozen[0]) < p.pid.k_p * 3 * p.open_band_m


def test_identify_lead_acts_on_the_pid_output_only_while_sliding() -> None:
    """u = u_pid + (lead_s/T)·(u_pid − u_prev), faded in with the reference speed as T_d; at
    rest (and in the frozen open loop) the command is the PID's / the held one."""
    p = TUNING.identify.law
    assert p.lead_s > 0 and p.pid.d_speed_m_s > 0
    no_lead = p._replace(lead_s=0.0)
    for v_d, gain in ((2 * p.pid.d_speed_m_s, p.lead_s / T),
                      (p.pid.d_speed_m_s / 2, p.lead_s / T / 2), (0.0, 0.0)):
        s = r = identify.IdentifyState()
        prev = 0.0  # the PID output before the first step
        for x_hat in (1e-3, 1e-3 + 2e-6, 1e-3 - 3e-6):
            m = common.Meas(x_hat, x_hat, 0.0, 1e-3, v_d, 0.0, 1e-3, v_d, 0.0)
            u, s = identify.step(0.0, T, m, s, p)
            u_pid, r = identify.step(0.0, T, m, r, no_lead)
            assert s.u_pid == pytest.approx(u_pid)  # the lead does not feed back into the PID
            assert u - u_pid == pytest.approx(gain * (u_pid - prev))
            prev = u_pid


def test_identify_feedforward_adds_the_reference_driven_lugre_model_and_nothing_else() -> None:
    """The two-pass sweep's second pass: with ``friction`` set the command is the plain law's
    plus feedforward.lugre_ff driven by the reference ahead, whatever the feedback; at rest
    the frozen command keeps it (its running mean includes it)."""
    plain = TUNING.identify.law
    with_ff = plain._replace(friction=PAPER)
    rnd = random.Random(5)
    s, r, z = identify.IdentifyState(), identify.IdentifyState(), 0.0
    for k in range(400):  # accelerate to 8 mm/s (the unstable band), noisy feedback
        v = min(k * T * 0.05, 8e-3)
        x = 1e-3 + 0.5 * v * k * T
        m = common.Meas(x, x + rnd.gauss(0, 1e-6), v + rnd.gauss(0, 1e-4), x, v, 0.0,
                        x + 1.5 * T * v, v, 0.0)
        u, s = identify.step(k * T, T, m, s, with_ff)
        u0, r = identify.step(k * T, T, m, r, plain)
        f_ff, z = feedforward.lugre_ff(z, m.v_ahead, PAPER, 0.0, T)
        assert u == pytest.approx(u0 + f_ff, abs=1e-9) and s.f_ff == pytest.approx(f_ff)
    assert s.f_ff == pytest.approx(feedforward.lugre_ff(s.z, 8e-3, PAPER, 0.0, 1.0)[0], rel=1e-3)
    # the same feedback history with or without it: the PID's own state does not see it
    assert s.pid == r.pid and s.u_pid == r.u_pid
    assert load_tuning().identify.law.friction is None  # pass 1 (the packaged tuning): none
    fed = load_tuning(overrides=[f"identification.friction_file={FRICTION_PAPER}"])
    assert fed.identify.law.friction == load_friction(FRICTION_PAPER)


def test_tuning_overrides_replace_values_and_are_checked_like_the_file() -> None:
    from valvebench.controller.tuning import TuningError
    t = load_tuning("stiff", overrides=["feedforward.pid.k_p=5e5", "estimator.q = 1e-3",
                                        "adaptive.ramp_s=0"])
    assert (t.feedforward.pid.k_p, t.estimator.q, t.adaptive.ramp_s) == (5e5, 1e-3, 0.0)
    assert t.pid == TUNING.pid and t.adaptive.pid == TUNING.adaptive.pid
    assert t.source == TUNING.source  # the file's path: the recorder attaches that file
    assert t.overrides == ("feedforward.pid.k_p=5e5", "estimator.q = 1e-3", "adaptive.ramp_s=0")
    with pytest.raises(TuningError, match=r"unknown key\(s\) \['feedforward\.pid\.kp'\]"):
        load_tuning(overrides=["feedforward.pid.kp=5e5"])
    with pytest.raises(TuningError, match=r"--set 'nope\.pid\.k_p=1': no table \[nope\]"):
        load_tuning(overrides=["nope.pid.k_p=1"])
    with pytest.raises(TuningError, match=r"\[adaptive\.pid\] is a table"):
        load_tuning(overrides=["adaptive.pid=1"])
    for bad in ("k_p=5e5", "feedforward.pid.k_p", ".pid.k_p=1"):
        with pytest.raises(TuningError, match="expected SECTION.KEY=VALUE"):
            load_tuning(overrides=[bad])
    with pytest.raises(TuningError, match=r"'k_p' must be a finite number, got 'five'"):
        load_tuning(overrides=["feedforward.pid.k_p=five"])
    with pytest.raises(TuningError, match=r"'k_p' = -1\.0 outside"):
        load_tuning(overrides=["pid.k_p=-1.0"])


def test_simulate_refuses_a_bad_override_naming_it(capsys) -> None:
    from valvebench.daq.cli import main
    assert main(["simulate", "--set", "adaptive.gama0=0.1", "--duration", "1"]) == 2
    assert "unknown key(s) ['adaptive.gama0']" in capsys.readouterr().err


def test_adaptive_feedback_form_is_chosen_by_key() -> None:
    from valvebench.controller.tuning import TuningError
    assert TUNING.adaptive.pid is not None  # packaged: the feed-forward baseline's PID
    assert load_tuning(overrides=["adaptive.feedback=paper"]).adaptive.pid is None
    assert load_tuning("stiff", overrides=['adaptive.feedback="pid"']).adaptive.pid \
        == TUNING.adaptive.pid
    with pytest.raises(TuningError, match=r"'feedback' must be \"pid\" or \"paper\", got 'pd'"):
        load_tuning(overrides=["adaptive.feedback=pd"])
    with pytest.raises(TuningError, match=r"unknown key\(s\) \['adaptive\.pid\.T_j'\]"):
        load_tuning(overrides=["adaptive.feedback=paper", "adaptive.pid.T_j=1"])


def test_run_descriptor_names_the_tuning_file_and_its_overrides_apart() -> None:
    """The recorder attaches the file ``tuning_file`` names, so it must stay a path."""
    import argparse
    from pathlib import Path

    from valvebench.controller.cli import run_descriptor
    from valvebench.daq.config import BenchConfig
    t = load_tuning("stiff", overrides=["pid.k_p=5e5"])
    args = argparse.Namespace(law="pid", profile="paper_sine", seed=0, duration=None,
                              fidelity="main_stage", friction=None)
    d = run_descriptor(args, t, BenchConfig(unit_under_test="PV-250 s/n 7", operator="ana"))
    assert (d["bench_id"], d["unit_under_test"], d["operator"]) == ("bench0", "PV-250 s/n 7", "ana")
    assert Path(d["tuning_file"]).read_text() == Path(TUNING.source).read_text()
    assert d["tuning_set"] == ["pid.k_p=5e5"] and d["law_params"]["k_p"] == 5e5
    assert d["tuning_base_file"] is None  # a layered tuning names its base too (attached)
    smooth = run_descriptor(args, load_tuning("smooth"), BenchConfig())
    assert Path(smooth["tuning_base_file"]).read_text() == Path(TUNING.source).read_text()


def test_a_tuning_with_a_base_changes_only_what_it_states(tmp_path) -> None:
    """``base = "stiff"``: the variant's keys laid over the packaged file, its relative
    friction files still the base's; ``--tuning NAME`` finds packaged variants."""
    from valvebench.controller.tuning import DEFAULT, PACKAGED, TuningError
    variant = tmp_path / "lab.toml"
    variant.write_text('base = "stiff"\n[adaptive.pid]\nk_p = 3e5\nT_i = inf\n')
    t = load_tuning(variant)
    assert (t.adaptive.pid.k_p, t.adaptive.pid.T_i) == (3e5, math.inf)
    assert t.adaptive.pid.T_d == TUNING.adaptive.pid.T_d and t.pid == TUNING.pid
    assert t.adaptive.friction == TUNING.adaptive.friction  # the base's friction_paper.toml
    assert (t.source, t.base_source) == (str(variant), str(PACKAGED["stiff"]))
    smooth = load_tuning("smooth")
    assert smooth.source == str(PACKAGED["smooth"]) == str(DEFAULT) == load_tuning().source
    assert smooth.adaptive.track_band_m_s > 0
    (tmp_path / "nested.toml").write_text('base = "lab.toml"\n')
    with pytest.raises(TuningError, match="has a 'base' of its own"):
        load_tuning(tmp_path / "nested.toml")
    with pytest.raises(TuningError, match=r"'smoth': no such file or packaged tuning \(packaged: "
                                          r"stiff, smooth\)"):
        load_tuning("smoth")
    (tmp_path / "typo.toml").write_text('base = "stiff"\n[adaptive]\ngama0 = 0\n')
    with pytest.raises(TuningError, match=r"unknown key\(s\) \['adaptive\.gama0'\]"):
        load_tuning(tmp_path / "typo.toml")


def test_adaptation_waits_while_the_spool_does_not_follow_the_reference() -> None:
    """``track_band_m_s``: no estimate moves while |v̂ − v_d| is outside the band, they move
    inside it (the same ε either way)."""
    p = TUNING.adaptive._replace(track_band_m_s=1e-3, ramp_s=0.0)
    st = adaptive.initial_state(p)._replace(z0=4e-5, z1=1e-5)
    for v_hat, moves in ((2.36e-3 + 2e-3, False), (2.36e-3 + 0.5e-3, True)):
        m = common.Meas(1e-3 - 1e-6, 1e-3 - 1e-6, v_hat, 1e-3, 2.36e-3, 0.0, 1e-3, 2.36e-3, 0.0)
        _, new = adaptive.step(1.0, T, m, st, p)
        assert (new.s0 != st.s0) == moves and (new.s != st.s) == moves
