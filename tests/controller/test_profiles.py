"""Reference profiles: the paper's sine, derivative consistency, ramp-in, errors."""

from pathlib import Path

import pytest

from valvebench.controller.profiles import ProfileError, load_profile, paper_sine

PROFILES = sorted((Path(__file__).parents[2] / "controller" / "profiles").glob("*.toml"))


def test_paper_sine_values() -> None:
    p = load_profile(PROFILES[0].with_name("paper_sine.toml"))
    x, v, a = p.sample(5.0)
    assert x == pytest.approx(7.5e-3) and abs(v) < 1e-12
    assert p.sample(22.5)[1] == pytest.approx(7.5e-3 * 0.1 * 3.141592653589793 * 0.70710678, rel=1e-6)


@pytest.mark.parametrize("path", PROFILES, ids=lambda p: p.stem)
def test_derivatives_are_consistent(path: Path) -> None:
    p, h = load_profile(path, seed=4), 1e-5
    for t in [0.3, 0.77, 1.3, 2.9, 4.1, 7.7, 10.1, 11.9]:
        (x0, v0, a0), (x1, v1, a1) = p.sample(t - h), p.sample(t + h)
        if abs(a1 - a0) > 1e-3 or abs(x1 - x0) > 2e-6:  # a jump (steps, kicks, ramps'
            continue  # reversal start): skip this point; 2e-6 m is 100 m/s over 2h
        assert (x1 - x0) / (2 * h) == pytest.approx(p.sample(t)[1], abs=1e-8)
        assert (v1 - v0) / (2 * h) == pytest.approx(p.sample(t)[2], abs=1e-5)
    assert p.sample(0.0) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)  # smooth start at rest


def test_random_phase_depends_on_seed_only() -> None:
    path = PROFILES[0].with_name("paper_sine_random_phase.toml")
    a, b, c = (load_profile(path, seed=s).sample(3.0) for s in (1, 1, 2))
    assert a == b and a != c


def test_after_duration_holds_at_rest() -> None:
    p = paper_sine(duration_s=5.0)
    assert p.sample(6.0) == (p.sample(5.0)[0], 0.0, 0.0)


@pytest.mark.parametrize("body, key", [
    ("kind = 'sine'\nduration_s = 1.0\nperiod_s = 20.0\n", "amplitude_m"),
    ("kind = 'sine'\nduration_s = 1.0\namplitude_m = 1e-3\nperiod_s = -1.0\n", "period_s"),
    ("kind = 'wobble'\nduration_s = 1.0\n", "kind"),
    ("kind = 'steps'\nduration_s = 1.0\nlevels = [[1.0]]\n", "levels"),
    ("kind = 'ramps'\nduration_s = 1.0\namplitude_m = 1e-3\nspeed_m_s = 1e-2\n"
     "accel_m_s2 = 1e-3\n", "accel_m_s2"),
    ("kind = 'sine'\namplitude_m = 1e-3\nperiod_s = 2.0\n", "duration_s"),
])
def test_errors_name_file_and_key(tmp_path: Path, body: str, key: str) -> None:
    f = tmp_path / "bad.toml"
    f.write_text("[profile]\n" + body)
    with pytest.raises(ProfileError, match=rf"bad\.toml.*profile\.{key}"):
        load_profile(f)


def test_sweep_runs_each_speed_both_ways_on_one_side(tmp_path) -> None:
    from valvebench.controller.setup import load_named_profile
    p = load_named_profile("identify_sweep")
    speeds = {round(p.sample(t)[1], 9) for t in [i * 1e-3 for i in range(int(p.duration_s * 1e3))]}
    assert {5e-4, -5e-4, 4e-2, -4e-2} <= speeds
    xs = [p.sample(i * 1e-2)[0] for i in range(300, int(p.duration_s * 100))]
    assert min(xs) >= 0.5e-3 - 1e-12 and max(xs) <= 7e-3 + 1e-12


def test_steps_with_their_own_rise_and_kicks(tmp_path) -> None:
    path = tmp_path / "k.toml"
    path.write_text('[profile]\nkind = "steps"\nduration_s = 3.0\nrise_s = 0.5\n'
                    'levels = [[0.0, 1e-3], [2.0, 2e-3, 0.0]]\n'
                    '[profile.kicks]\nstart_s = 1.0\ncount = 3\nhold_s = 0.1\nsize_m = 5e-6\n')
    p = load_profile(path)
    assert 0.0 < p.sample(0.25)[0] < 1e-3 and p.sample(0.25)[1] > 0.0  # the 0.5 s rise
    kicks = [p.sample(t) for t in (1.05, 1.15, 1.25, 1.35)]
    assert [x for x, _, _ in kicks] == pytest.approx([1.005e-3, 0.995e-3, 1.005e-3, 1e-3])
    assert all(v == 0.0 and a == 0.0 for _, v, a in kicks)  # jumps: the reference rests
    assert p.sample(1.999)[0] == pytest.approx(1e-3) and p.sample(2.0) == (2e-3, 0.0, 0.0)


def test_kicks_errors_name_the_key(tmp_path) -> None:
    path = tmp_path / "k.toml"
    path.write_text('[profile]\nkind = "steps"\nduration_s = 3.0\nlevels = [[0.0, 1e-3]]\n'
                    '[profile.kicks]\nstart_s = 1.0\nhold_s = 0.1\nsize_m = 5e-6\n')
    with pytest.raises(ProfileError, match=r"k\.toml.*profile\.kicks\.count"):
        load_profile(path)


def test_sweep_profile_errors(tmp_path) -> None:
    path = tmp_path / "s.toml"
    path.write_text('[profile]\nkind = "sweep"\nspeeds_m_s = [1e-3, -2e-3]\nlow_m = 0.5e-3\n'
                    'high_m = 7e-3\naccel_m_s2 = 0.5\ncruise_s = 1.0\n')
    with pytest.raises(ProfileError, match="speeds_m_s"):
        load_profile(path)


SINE = '[profile]\nkind = "sine"\namplitude_m = 7.5e-3\nperiod_s = 20.0\nduration_s = 40.0\n' \
       'ramp_in_s = 1.0\n'


@pytest.mark.parametrize("phase_rad, lengthened", [(2.9, False), (0.0, True), (1.5, True), (4.0, True)])
def test_a_ramp_in_within_a_speed_lasts_until_the_reference_keeps_to_it(
        tmp_path: Path, phase_rad: float, lengthened: bool) -> None:
    """``ramp_in_max_speed_m_s``: the windowed sine moves no faster than 2.5 mm/s over the whole
    ramp-in, checked by differencing the reference at 1 ms, not by the rule's own sampling. Near
    its peak (1.5 rad) the 1 s window asks ~14 mm/s, from the centre outwards (0 rad) 4.1 mm/s;
    a sine that starts heading for the centre (2.9 rad) keeps its 1 s."""
    plain, within = tmp_path / "plain.toml", tmp_path / "within.toml"
    plain.write_text(SINE + f"phase_rad = {phase_rad}\n")
    within.write_text(SINE + f"phase_rad = {phase_rad}\nramp_in_max_speed_m_s = 2.5e-3\n")
    before, after = load_profile(plain), load_profile(within)
    speeds = [abs(after.sample((i + 1) * 1e-3)[0] - after.sample(i * 1e-3)[0]) / 1e-3
              for i in range(int(after.ramp_in_s * 1e3))]
    assert max(speeds) <= 2.5e-3 * (1 + 1e-3)
    assert (after.ramp_in_s > 1.0) is lengthened and after.ramp_in_s >= before.ramp_in_s
    later = after.ramp_in_s + 0.5  # after the ramp-in both are the same sine
    assert after.sample(later) == before.sample(later)
    if lengthened:
        assert max(abs(before.sample(i * 1e-3)[1]) for i in range(1000)) > 2.5e-3


def test_a_ramp_in_speed_below_the_shapes_own_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "slow.toml"
    path.write_text(SINE + "ramp_in_max_speed_m_s = 1e-3\n")  # the sine itself peaks at 2.36
    with pytest.raises(ProfileError, match=r"slow\.toml.*profile\.ramp_in_max_speed_m_s"):
        load_profile(path)
